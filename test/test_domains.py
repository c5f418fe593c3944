"""sea_ros_common.domains: one run per ROS domain id, through the ids' lock files."""

import subprocess
import sys

import pytest

from sea_ros_common.domains import lock_free_domain, lock_path

HOLD = '''
import sys, time
from sea_ros_common.domains import lock_free_domain
held = lock_free_domain([int(i) for i in sys.argv[1:]])
print(held[0] if held else 'none', flush=True)
time.sleep(30)
'''


def _holder(ids):
    """A process that holds the first free id of ``ids`` (prints it) until killed."""
    proc = subprocess.Popen([sys.executable, '-c', HOLD, *map(str, ids)],
                            stdout=subprocess.PIPE, text=True)
    return proc, proc.stdout.readline().strip()


@pytest.mark.process
def test_an_id_held_elsewhere_is_skipped_and_none_when_all_are():
    # Ids far from the test runs' own (1..101), so no run of the suite holds them.
    ids = [190, 191]
    proc, first = _holder(ids)
    try:
        assert first in ('190', '191')
        held = lock_free_domain(ids)
        assert held is not None and str(held[0]) != first
        try:
            # Both held (the lock is per open file: this process's second try fails too).
            assert lock_free_domain(ids) is None
            other, second = _holder(ids)
            try:
                assert second == 'none'
            finally:
                other.kill()
                other.wait()
        finally:
            held[1].close()
        again = lock_free_domain(ids)                   # closing the file freed its id
        assert again is not None and str(again[0]) != first
        again[1].close()
    finally:
        proc.kill()
        proc.wait()
    assert lock_path(190).endswith('sea_test_domain_190.lock')
