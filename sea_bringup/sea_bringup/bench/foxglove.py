"""The live Foxglove bridge's cost on the loop: the same runs without and with ``sea_foxglove``
beside the nodes and one client subscribed to every channel it serves."""

from __future__ import annotations

import contextlib
import json
import struct
import threading
import time

from ..processes import NodeProcess
from .loops import lockstep_run, realtime_run

__all__ = ['foxglove_cost', 'bridge_with_client']

#: [Hz] The realtime runs' rate.
RATE_HZ = 1000.0
#: What the shipped layout (config/foxglove/sea_tuning.json) subscribes to: its plots read
#: controller_state; the parameters and the diagnostics come beside it.
LAYOUT_TOPICS = ('/controller_state', '/diagnostics', '/parameter_events')


class _Client:
    """A WebSocket client of the bridge (``websockets``, subprotocol ``foxglove.sdk.v1``) that
    subscribes to every advertised channel and counts the messages, read in a thread."""

    def __init__(self, port: int, topics=None, after_clock: bool = False):
        from websockets.sync.client import connect
        self.topics = None if topics is None else set(topics)
        self.after_clock = after_clock
        self._clock_sub = None
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(
            f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'], open_timeout=30,
            max_size=None))
        self.messages = 0
        self.channels = {}
        self.subscribed = threading.Event()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op.get('op') == 'advertise':
                        self.channels.update({c['topic']: c['id'] for c in op['channels']
                                              if self.topics is None or c['topic'] in self.topics})
                        if self.after_clock:
                            # /clock first (the bridge reads it anyway): the rest once the
                            # simulator steps (see bridge_with_client).
                            self._clock_sub = self.channels['/clock']
                            self._subscribe([self._clock_sub])
                        else:
                            self._subscribe(self.channels.values())
                        self.subscribed.set()
                elif frame and frame[0] == 1:
                    sub, _ = struct.unpack_from('<IQ', frame, 1)
                    self.messages += 1
                    if sub == self._clock_sub and self.after_clock:
                        self.after_clock = False
                        self._subscribe(i for i in self.channels.values() if i != sub)
        except Exception:   # noqa: BLE001 - the connection closed: counting ends
            pass

    def _subscribe(self, ids):
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': i, 'channelId': i} for i in ids]}))

    def close(self):
        self._stack.close()
        self.thread.join(5.0)


@contextlib.contextmanager
def bridge_with_client(log_dir: str, tag: str, topics=None, after_clock: bool = False):
    """``sea_foxglove`` (any free port) and one client subscribed to every channel (or to
    those of ``topics``); yields a dict filled at the end with ``messages`` (received by the
    client), ``seconds`` (wall time), ``bridge_cpu_s`` (the bridge's CPU time over it) and
    ``channels`` (subscribed).

    ``after_clock``: subscribe to /clock, and to the rest on its first message. A lockstep
    simulator starts once ``wait_for_subscribers`` readers of joint_states are matched, and
    counts the bridge's among them: subscribed ahead, the bridge would let it start before
    the session's own reader is matched (which then misses the first steps)."""
    bridge = NodeProcess('sea_bringup', 'sea_foxglove', [], log_dir, tag=tag,
                         arguments=['--port', '0']).start()
    figures = {}
    client = None
    try:
        deadline = time.monotonic() + 60.0
        port = None
        while port is None:
            with open(bridge.stdout_path, encoding='utf-8') as handle:
                for line in handle:
                    if 'serving ws://' in line:
                        port = int(line.split('ws://', 1)[1].split()[0].rsplit(':', 1)[1])
            if port is None:
                if not bridge.is_running() or time.monotonic() > deadline:
                    raise RuntimeError(f'sea_foxglove did not serve: {bridge.output()}')
                time.sleep(0.05)
        client = _Client(port, topics, after_clock)
        if not client.subscribed.wait(30.0):
            raise RuntimeError('sea_foxglove advertised no channels within 30 s')
        cpu, start = bridge.cpu_seconds(), time.monotonic()
        yield figures
        figures.update(messages=client.messages, seconds=time.monotonic() - start,
                       bridge_cpu_s=bridge.cpu_seconds() - cpu, channels=len(client.channels))
    finally:
        if client is not None:
            client.close()
        code = bridge.stop()
        if code != 0 and 'messages' in figures:
            raise RuntimeError(f'sea_foxglove exited {code}: {bridge.output()[-400:]}')


def _pairs(rounds: int, kinds=(False, True)):
    """``(round, kind)`` in ABBA order (ABCCBA for three kinds): a load that drifts during
    the runs weighs on every kind alike."""
    for index in range(rounds):
        for kind in (kinds if index % 2 == 0 else tuple(reversed(kinds))):
            yield index, kind


def _mean(values) -> float:
    return sum(values) / len(values)


def foxglove_cost(params_file: str, log_dir: str, realtime_seconds: float,
                  lockstep_seconds: float, rounds: int = 2) -> tuple[list[str], dict]:
    """The realtime 1 kHz late fraction and the lockstep rate without the bridge and with it
    and one client subscribed to everything: ``rounds`` runs of each, in ABBA order.

    Returns
    -------
    lines : list of str
        The printout.
    numbers : dict
        The means over the rounds: ``foxglove_baseline_realtime_late_fraction``,
        ``foxglove_realtime_late_fraction``, ``foxglove_layout_realtime_late_fraction`` (a
        client on :data:`LAYOUT_TOPICS` only), ``foxglove_baseline_lockstep_steps_per_s``,
        ``foxglove_lockstep_steps_per_s``; over the realtime runs with the bridge,
        ``foxglove_messages_per_s`` (received by the client) and
        ``foxglove_bridge_cpu_fraction`` (of one core); ``foxglove_runs``: each run's figure.
    """
    late = {'baseline': [], 'all': [], 'layout': []}
    relays = {'all': [], 'layout': []}
    for index, kind in _pairs(rounds, ('baseline', 'all', 'layout')):
        tag = f'foxglove_{kind}_realtime_{index}'
        if kind == 'baseline':
            result = realtime_run(params_file, log_dir, RATE_HZ, realtime_seconds, tag=tag)
        else:
            topics = LAYOUT_TOPICS if kind == 'layout' else None
            with bridge_with_client(log_dir, f'{tag}_bridge', topics) as relay:
                result = realtime_run(params_file, log_dir, RATE_HZ, realtime_seconds, tag=tag)
            relays[kind].append(relay)
        late[kind].append(result['late_fraction'])
    rates = {False: [], True: []}
    for index, with_bridge in _pairs(rounds):
        tag = f'foxglove{"" if with_bridge else "_baseline"}_lockstep_{index}'
        if with_bridge:
            with bridge_with_client(log_dir, f'{tag}_bridge', after_clock=True):
                result = lockstep_run(params_file, log_dir, lockstep_seconds, tag=tag)
        else:
            result = lockstep_run(params_file, log_dir, lockstep_seconds, tag=tag)
        if result['codes'] != {'sim': 0, 'controller': 0}:
            raise RuntimeError(f'{tag}: exit codes {result["codes"]}')
        rates[with_bridge].append(result['steps_per_s'])
    seconds = sum(r['seconds'] for r in relays['all'])
    numbers = {
        'foxglove_baseline_realtime_late_fraction': _mean(late['baseline']),
        'foxglove_realtime_late_fraction': _mean(late['all']),
        'foxglove_layout_realtime_late_fraction': _mean(late['layout']),
        'foxglove_baseline_lockstep_steps_per_s': _mean(rates[False]),
        'foxglove_lockstep_steps_per_s': _mean(rates[True]),
        'foxglove_messages_per_s': sum(r['messages'] for r in relays['all']) / seconds,
        'foxglove_bridge_cpu_fraction': sum(r['bridge_cpu_s'] for r in relays['all']) / seconds,
        'foxglove_runs': {'realtime_late_fraction': late,
                          'lockstep_steps_per_s': {'baseline': rates[False],
                                                   'bridge': rates[True]}},
    }

    ratio = (numbers['foxglove_lockstep_steps_per_s']
             / numbers['foxglove_baseline_lockstep_steps_per_s'])

    def runs(values, scale, digits):
        return ', '.join(f'{scale * v:.{digits}f}' for v in values)
    lines = [
        f'foxglove, realtime {RATE_HZ:g} Hz, {rounds} x {realtime_seconds:g} s each: late '
        f'commands {100 * numbers["foxglove_baseline_realtime_late_fraction"]:.3f} % without '
        f'the bridge ({runs(late["baseline"], 100, 3)}), '
        f'{100 * numbers["foxglove_realtime_late_fraction"]:.3f} % with it and a client '
        f'subscribed to its {relays["all"][0]["channels"]} channels '
        f'({runs(late["all"], 100, 3)}; {numbers["foxglove_messages_per_s"]:.0f} messages/s '
        f'relayed, the bridge {100 * numbers["foxglove_bridge_cpu_fraction"]:.1f} % of a '
        f'core), {100 * numbers["foxglove_layout_realtime_late_fraction"]:.3f} % with a client '
        f'on the layout\'s {", ".join(LAYOUT_TOPICS)} ({runs(late["layout"], 100, 3)})',
        f'foxglove, lockstep, {rounds} x {lockstep_seconds:g} s of sim time each way: '
        f'{numbers["foxglove_baseline_lockstep_steps_per_s"]:.0f} steps/s without the bridge '
        f'({runs(rates[False], 1, 0)}), {numbers["foxglove_lockstep_steps_per_s"]:.0f} with it '
        f'({runs(rates[True], 1, 0)}; {ratio:.2f})',
    ]
    return lines, numbers
