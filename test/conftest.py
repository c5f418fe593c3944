"""Test-run environment: keep DDS on loopback and give each run its own ROS domain.

This runs at import time, before any test module imports rclpy, because the RMW reads
these variables when a context is created (and child processes inherit them):

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: discovery never leaves the machine.
- ``ROS_STATIC_PEERS`` emptied: no unicast peers elsewhere either.
- ``ROS_DOMAIN_ID``: ``SEA_TEST_DOMAIN_ID`` if set, else the first id in 1..101, starting
  from one derived from this pytest process id, whose lock file
  (``<tmp>/sea_test_domain_<id>.lock``, ``flock``) no other test run holds: two test runs on
  one machine never share a domain (a pid-derived id alone collided about once in a hundred
  pairs). The lock is held until the process ends. 0, the default domain of interactive
  use, is never picked (sea_ros_common.domains, which sea_bag replay takes its domain from too).
"""

import atexit
import os
import tempfile

from sea_ros_common.domains import DOMAIN_IDS, lock_free_domain

DOMAIN_ID_MIN, DOMAIN_ID_MAX = DOMAIN_IDS[0], DOMAIN_IDS[-1]


_LOCK = None   # the open lock file of the domain this run holds


def _locked_domain_id():
    global _LOCK
    held = lock_free_domain(DOMAIN_IDS)
    if held is None:
        raise RuntimeError(f'every ROS domain id {DOMAIN_ID_MIN}..{DOMAIN_ID_MAX} is held by '
                           'another test run (lock files sea_test_domain_*.lock in '
                           f'{tempfile.gettempdir()}); set SEA_TEST_DOMAIN_ID')
    domain_id, _LOCK = held
    atexit.register(_LOCK.close)
    return domain_id


def _pick_domain_id():
    override = os.environ.get('SEA_TEST_DOMAIN_ID')
    if override is None or override == '':
        return _locked_domain_id()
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


# -- the two halves: fast tests (no processes, no DDS) and process tests ----------------------

import subprocess  # noqa: E402

import pytest  # noqa: E402

PROCESS_MARK = 'process'
SLOW_MARK = 'slow'


def pytest_configure(config):
    config.addinivalue_line(
        'markers', f'{PROCESS_MARK}: starts a process or a DDS participant '
        '(left out of `make test-fast`, which runs -m "not process and not slow")')
    config.addinivalue_line(
        'markers', f'{SLOW_MARK}: no process, but many seconds of numerics (left out of '
        '`make test-fast`, run by `make test`)')
    _guard_rclpy_init()


_FAST_TEST = None   # node id of the fast test now running (fixtures included), else None
_REAL_EXECUTE_CHILD = subprocess.Popen._execute_child


def _refuse_in_fast_test(what):
    raise RuntimeError(f'{_FAST_TEST} {what} but is not marked @pytest.mark.{PROCESS_MARK}')


def _guarded_execute_child(self, *args, **kwargs):
    if _FAST_TEST is not None:
        _refuse_in_fast_test('starts a process')
    return _REAL_EXECUTE_CHILD(self, *args, **kwargs)


subprocess.Popen._execute_child = _guarded_execute_child


def _guard_rclpy_init():
    import rclpy
    real_init = rclpy.init

    def init(*args, **kwargs):
        if _FAST_TEST is not None:
            _refuse_in_fast_test('initialises rclpy (a DDS participant)')
        return real_init(*args, **kwargs)
    rclpy.init = init


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Make the split hold: from before its fixtures (session-scoped ones too) to after its
    teardown, a test not marked ``process`` fails if it starts a process or initialises
    rclpy (a DDS participant), so ``make test-fast`` stays fast and DDS-free."""
    global _FAST_TEST
    _FAST_TEST = None if item.get_closest_marker(PROCESS_MARK) else item.nodeid


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item, nextitem):
    global _FAST_TEST
    _FAST_TEST = None
