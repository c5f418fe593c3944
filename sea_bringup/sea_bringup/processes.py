"""Node processes started the way ``ros2 run`` starts them, and ended by their id.

Executables are found as ``ros2 run <package> <executable>`` finds them (:func:`executable`):
the package's prefix from the ament index, then ``lib/<package>/<executable>``. A process is
always ended by its own id (SIGINT, then SIGKILL if it hangs), also when the caller fails;
how, and why its group stays in this session, is in :class:`NodeProcess`.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

from ament_index_python.packages import get_package_prefix

__all__ = ['executable', 'NodeProcess', 'stop_children_on_sigterm']


def executable(package: str, name: str) -> str:
    """Path of ``name`` in ``package``, as ``ros2 run`` resolves it."""
    path = os.path.join(get_package_prefix(package), 'lib', package, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'no executable {name!r} in package {package!r}: {path}')
    return path


class NodeProcess:
    """A node started as its own process; use as a context manager.

    Each process leads its own process group and the stop signal goes to that group, as a
    terminal's Ctrl-C reaches ``ros2 run`` and the node under it alike. The group stays in
    this program's session (not ``start_new_session``): a group in a session of its own is
    orphaned, and the recorder test that stops and continues a node (SIGSTOP, SIGCONT) then
    hung in 1 of 4 runs. CPU time and resident memory are read from ``/proc/<pid>`` (the pid
    is the node's own: the executable is a script the kernel runs directly, no shell
    between); :meth:`wait_ended` waits for its end without reaping it, so that its CPU time
    can still be read.

    Parameters
    ----------
    package, name : str
        Package and executable.
    ros_args : list of str
        Arguments after ``--ros-args`` (``--params-file``, ``-p``, ``-r``).
    log_dir : path-like
        Folder for the process's stdout/stderr.
    tag : str, optional
        Name of the log files (default: ``name``).
    arguments : list of str
        The program's own arguments, before ``--ros-args``.
    """

    def __init__(self, package: str, name: str, ros_args=(), log_dir='.', tag=None,
                 arguments=()):
        self.command = [executable(package, name), *arguments, '--ros-args', *ros_args]
        tag = tag or name
        self.stdout_path = os.path.join(log_dir, f'{tag}.stdout')
        self.stderr_path = os.path.join(log_dir, f'{tag}.stderr')
        self.process = None

    def start(self) -> 'NodeProcess':
        self._stdout = open(self.stdout_path, 'wb')
        self._stderr = open(self.stderr_path, 'wb')
        self.process = subprocess.Popen(self.command, stdout=self._stdout, stderr=self._stderr,
                                        stdin=subprocess.DEVNULL, env=os.environ.copy(),
                                        process_group=0)
        return self

    def send(self, sig) -> None:
        """Send ``sig`` to the process's group (it leads it: its pid is the group id)."""
        try:
            os.killpg(self.process.pid, sig)
        except ProcessLookupError:
            pass

    def stop(self, sig=signal.SIGINT, timeout=15.0) -> int:
        """End the process (by its id) and return its exit code."""
        if self.process is None:
            return 0
        if self.process.poll() is None:
            self.send(sig)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.send(signal.SIGKILL)
                self.process.wait()
        self._stdout.close()
        self._stderr.close()
        return self.process.returncode

    def kill(self) -> None:
        """SIGKILL, as a crash would."""
        self.send(signal.SIGKILL)
        self.process.wait()

    def is_running(self) -> bool:
        """True while the process has not ended."""
        return self.process is not None and self.process.poll() is None

    def wait(self, timeout: float) -> int:
        return self.process.wait(timeout)

    def wait_ended(self, timeout: float, period: float = 0.005) -> bool:
        """Wait until the process has ended, without reaping it; True if it has.

        Its ``/proc`` entry, and :meth:`cpu_seconds` with it, stays readable until
        :meth:`wait`, :meth:`stop` or :meth:`is_running` reaps it.
        """
        deadline = time.monotonic() + timeout
        while True:
            try:
                if os.waitid(os.P_PID, self.process.pid,
                             os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None:
                    return True
            except ChildProcessError:   # reaped already
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(period)

    def cpu_seconds(self) -> float:
        """CPU time of the process so far, user + system, all its threads [s]
        (``utime + stime`` of ``/proc/<pid>/stat``, in clock ticks of ``SC_CLK_TCK``)."""
        with open(f'/proc/{self.process.pid}/stat', encoding='utf-8', errors='replace') as stat:
            text = stat.read()
        # Fields after the command name "(...)": state is field 3, utime 14, stime 15.
        fields = text[text.rindex(')') + 2:].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

    def rss_bytes(self) -> int:
        """Resident memory of the process [B] (``VmRSS`` of ``/proc/<pid>/status``)."""
        with open(f'/proc/{self.process.pid}/status', encoding='utf-8',
                  errors='replace') as status:
            for line in status:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) * 1024
        raise ProcessLookupError(f'no VmRSS for pid {self.process.pid} (ended?)')

    def output(self) -> str:
        with open(self.stdout_path, 'rb') as out, open(self.stderr_path, 'rb') as err:
            return (out.read() + err.read()).decode(errors='replace')

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def stop_children_on_sigterm() -> None:
    """Make SIGTERM end this program as Ctrl-C does: through ``KeyboardInterrupt``, so the
    ``with`` blocks of its :class:`NodeProcess` children stop them (they lead their own
    process groups and no longer get the terminal's signals themselves)."""
    def interrupt(signum, frame):   # noqa: ARG001 - signal handler signature
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, interrupt)
