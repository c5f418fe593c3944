"""Test-run environment: keep DDS on loopback and give each run its own ROS domain.

This runs at import time, before any test module imports rclpy, because the RMW reads
these variables when a context is created (and child processes inherit them):

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: discovery never leaves the machine.
- ``ROS_STATIC_PEERS`` emptied: no unicast peers elsewhere either.
- ``ROS_DOMAIN_ID``: ``SEA_TEST_DOMAIN_ID`` if set, else derived from this pytest
  process id into 1..101, so two test runs on one machine do not see each other's
  nodes (0, the default domain of interactive use, is never picked).
"""

import os

DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 101  # highest id the ROS 2 docs advise on Linux (ports above it
#                       can fall into the ephemeral port range)


def _pick_domain_id():
    override = os.environ.get('SEA_TEST_DOMAIN_ID')
    if override is None or override == '':
        return DOMAIN_ID_MIN + os.getpid() % (DOMAIN_ID_MAX - DOMAIN_ID_MIN + 1)
    try:
        domain_id = int(override)
    except ValueError:
        raise ValueError(f'SEA_TEST_DOMAIN_ID = {override!r} is not an integer') from None
    if not 0 <= domain_id <= DOMAIN_ID_MAX:
        raise ValueError(f'SEA_TEST_DOMAIN_ID = {domain_id} is outside 0..{DOMAIN_ID_MAX}')
    return domain_id


os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_STATIC_PEERS'] = ''
os.environ['ROS_DOMAIN_ID'] = str(_pick_domain_id())


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
