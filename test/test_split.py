"""The suite's two halves hold: a test not marked ``process`` cannot start a process or a DDS
participant (conftest's guard), so ``make test-fast`` is what it says."""

import subprocess

import pytest
import rclpy


def test_a_fast_test_cannot_start_a_process():
    with pytest.raises(RuntimeError, match='starts a process but is not marked'):
        subprocess.run(['true'], check=True)


def test_a_fast_test_cannot_start_dds():
    with pytest.raises(RuntimeError, match='initialises rclpy'):
        rclpy.init(context=rclpy.Context())


@pytest.mark.process
def test_a_process_test_may():
    subprocess.run(['true'], check=True)
