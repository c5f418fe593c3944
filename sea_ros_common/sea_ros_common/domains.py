"""ROS domain ids held by one run, so that runs side by side on one machine never meet.

Each id has a lock file (``<tmp>/sea_test_domain_<id>.lock``, an ``flock`` held while the
file is open): the test runs (test/conftest.py) and ``sea_bag replay`` take an id from the
same files, so neither shares a DDS domain with another run of either.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from typing import IO, Sequence

__all__ = ['DOMAIN_IDS', 'lock_path', 'lock_free_domain']

#: The ids taken from: those the ROS 2 docs advise on Linux (ports above 101 can clash with
#: the ephemeral range), but 0, the default of interactive use.
DOMAIN_IDS = range(1, 102)


def lock_path(domain_id: int) -> str:
    """The lock file of ``domain_id``."""
    return os.path.join(tempfile.gettempdir(), f'sea_test_domain_{domain_id}.lock')


def lock_free_domain(ids: Sequence[int] = DOMAIN_IDS) -> tuple[int, IO] | None:
    """The first id of ``ids`` (from this process id modulo their count on, so that runs
    started together try different ones first) whose lock this process takes.

    Returns
    -------
    (int, file) or None
        The id and the open lock file that holds it (keep it open for as long as the id is
        used; closing it, or the process ending, frees the id); None if every id is held.
    """
    first = os.getpid() % len(ids)
    for offset in range(len(ids)):
        domain_id = ids[(first + offset) % len(ids)]
        handle = open(lock_path(domain_id), 'a+', encoding='utf-8')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain_id, handle
    return None
