"""One-status /diagnostics messages, as both nodes publish them about once a second."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

__all__ = ['OK', 'WARN', 'ERROR', 'status_array']

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def status_array(stamp, name: str, hardware_id: str, level: bytes, message: str,
                 values: dict) -> DiagnosticArray:
    """A DiagnosticArray holding one status; ``values`` become its key/value pairs."""
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    return DiagnosticArray(header=Header(stamp=stamp), status=[status])
