"""Every process of the stack exits 0 when it is stopped (SIGINT), also while its peer still
talks to it: the ping-pong pair and the two nodes in realtime, each stopped many times in a
row at varying moments (sea_ros_common.runner.StopSignals: rclpy's own signal handlers, which
act from a thread of their own, made the pong exit 1 or crash as it was stopped). A guard
against that race coming back, not a proof of its absence: it shows under load."""

import os
import random
import shutil
import time

import pytest

from ros_harness import controller_process, sim_process

from sea_bringup.client import client_node
from sea_bringup.pingpong import PING_TOPIC, PONG_TOPIC
from sea_bringup.processes import NodeProcess
from sea_bringup.session import wait_subscribed
from sea_ros_common import interfaces as io

#: Ping-pong pairs and node pairs stopped (the file takes some 30-50 s on a loaded 2-core
#: machine; the loop that showed the failure ran 150 stops, see sea_ros_common.runner).
PINGPONG_STOPS = 10
NODE_PAIR_STOPS = 4


def _pingpong(tmp_path, role, tag, *arguments):
    process = NodeProcess('sea_bringup', 'sea_pingpong', [], tmp_path, tag=tag,
                          arguments=['--role', role, *arguments])
    if role == 'pong' and shutil.which('taskset'):
        # On one CPU the main thread and rclpy's signal thread take turns: with rclpy's own
        # handlers the pong so failed 21 of 150 stops on a loaded machine (but 0 of 40 here
        # on an idler one: the race needs that thread preempted); 0 of 150 without them.
        cpu = min(os.sched_getaffinity(0))
        process.command = ['taskset', '-c', str(cpu), *process.command]
    return process


@pytest.mark.process
def test_the_pong_exits_0_when_stopped_in_mid_traffic(tmp_path):
    rng = random.Random(11)
    codes = []
    with client_node() as client:
        for n in range(PINGPONG_STOPS):
            with _pingpong(tmp_path, 'pong', f'pong_{n}') as pong, \
                    _pingpong(tmp_path, 'ping', f'ping_{n}', '--seconds', '60') as ping:
                # Both subscribed: past rclpy.init and the signal handlers, and ping sends.
                wait_subscribed(client.node, [f'/{PING_TOPIC}'], 'sea_pong')
                wait_subscribed(client.node, [f'/{PONG_TOPIC}'], 'sea_ping')
                time.sleep(rng.uniform(0.0, 0.4))
                codes.append((pong.stop(), ping.stop()))
            if codes[-1] != (0, 130):
                pytest.fail(f'stop {n}: (pong, ping) exit codes {codes[-1]}; pong: '
                            + ' | '.join(pong.output().splitlines()[-5:]))
    assert codes == [(0, 130)] * PINGPONG_STOPS


@pytest.mark.process
def test_the_nodes_exit_0_when_stopped_in_realtime(tmp_path):
    rng = random.Random(12)
    with client_node() as client:
        for n in range(NODE_PAIR_STOPS):
            with controller_process(tmp_path, f'controller_{n}',
                                    '-p', 'control_rate_hz:=1000.0') as controller, \
                    sim_process(tmp_path, f'sim_{n}', '-p', 'time_mode:=realtime',
                                '-p', 'rate_hz:=1000.0') as sim:
                wait_subscribed(client.node, [f'/{io.JOINT_STATES}'], 'sea_control_node')
                wait_subscribed(client.node, [f'/{io.MOTOR_CURRENT_COMMAND}'],
                                'sea_plant_sim_node')
                time.sleep(rng.uniform(0.0, 0.4))
                # Either one first: the other is then stopped while its peer is gone.
                first, second = (sim, controller) if n % 2 else (controller, sim)
                codes = (first.stop(), second.stop())
            assert codes == (0, 0), (
                f'stop {n}: exit codes {codes}; '
                + ' | '.join((first.output() + second.output()).splitlines()[-6:]))
