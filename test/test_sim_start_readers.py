"""The simulator's start waits for the readers of every topic it publishes, not for
joint_states alone: a recorder (``wait_for_recorders``) then has every step of every topic.
The recorded runs (lockstep and realtime) are in test_recorder.py.
"""

from __future__ import annotations

import pytest

from sea_core.params import SeaParameterError
from sea_core.simulator import SIMULATOR_TABLE, START_TOPICS, readers_missing, start_readers


def test_without_recorders_lockstep_waits_as_before_and_realtime_not_at_all():
    """wait_for_recorders 0: joint_states wait_for_subscribers, spring_torque the controller,
    nothing more (what the lockstep simulator always waited for); realtime starts at once."""
    assert start_readers(2, 0, lockstep=True) == {
        'joint_states': 2, 'spring_torque': 1, 'external_torque': 0, 'ground_truth': 0,
        'clock': 0}
    assert start_readers(1, 0, lockstep=False) == {}
    assert [spec.default for spec in SIMULATOR_TABLE if spec.name == 'wait_for_recorders'] == [0]


def test_a_recorder_is_waited_for_on_every_topic_the_simulator_publishes():
    needed = start_readers(3, 1, lockstep=True)          # controller, client, recorder
    assert set(needed) == set(START_TOPICS)
    assert needed == {'joint_states': 3, 'spring_torque': 2, 'external_torque': 1,
                      'ground_truth': 1, 'clock': 1}
    # joint_states at least the controller and the recorders, whatever wait_for_subscribers says.
    assert start_readers(1, 2, lockstep=True)['joint_states'] == 3
    # Realtime publishes no /clock; it waits only when asked to.
    assert start_readers(2, 1, lockstep=False) == {
        'joint_states': 2, 'spring_torque': 2, 'external_torque': 1, 'ground_truth': 1}


def test_readers_missing_names_each_topic_short_of_readers():
    needed = start_readers(3, 1, lockstep=True)
    # The recorder's joint_states reader matched, its ground_truth and /clock ones not yet:
    # the case the simulator used to start in.
    matched = {'joint_states': 3, 'spring_torque': 2, 'external_torque': 1, 'ground_truth': 0}
    assert readers_missing(needed, matched) == {'ground_truth': (0, 1), 'clock': (0, 1)}
    assert readers_missing(needed, {**matched, 'ground_truth': 1, 'clock': 2}) == {}


def test_bad_reader_counts_are_refused_with_their_values():
    with pytest.raises(SeaParameterError, match='wait_for_recorders = -1'):
        start_readers(1, -1, lockstep=True)
    with pytest.raises(SeaParameterError, match='wait_for_subscribers = 0'):
        start_readers(0, 0, lockstep=True)
