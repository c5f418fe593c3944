"""The pingpong section, the yardstick: the bare rclpy ping-pong's round trips per second."""

from __future__ import annotations

import json

from ..processes import NodeProcess

__all__ = ['pingpong_rate']


def pingpong_rate(log_dir: str, seconds: float) -> tuple[str, dict]:
    """Round trips per second of the bare rclpy ping-pong (``sea_pingpong``, two processes).

    Returns the printed line and ping's JSON line (``round_trips_per_s``, ``median_us``,
    ``p99_us``, ``round_trips``, ``seconds``).
    """
    with NodeProcess('sea_bringup', 'sea_pingpong', [], log_dir, tag='pingpong_pong',
                     arguments=['--role', 'pong']) as pong, \
            NodeProcess('sea_bringup', 'sea_pingpong', [], log_dir, tag='pingpong_ping',
                        arguments=['--role', 'ping', '--seconds', f'{seconds:g}']) as ping:
        code = ping.wait(timeout=seconds + 120.0)
        pong_code = pong.stop()
    lines = ping.output().splitlines()
    if code != 0 or not lines or not lines[-1].startswith('{'):
        raise RuntimeError(f'sea_pingpong --role ping: exit code {code}: '
                           + ' | '.join(lines[-3:]))
    if pong_code != 0:
        raise RuntimeError(f'sea_pingpong --role pong: exit code {pong_code}: '
                           + ' | '.join(pong.output().splitlines()[-3:]))
    result = json.loads(lines[-1])
    return (f'ping-pong (two processes, Float64 each way): {result["round_trips_per_s"]:.0f} '
            f'round trips/s, median {result["median_us"]:.0f} us, p99 {result["p99_us"]:.0f} us',
            result)
