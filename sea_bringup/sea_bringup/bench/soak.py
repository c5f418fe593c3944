"""The soak section: a long realtime run with the recorder."""

from __future__ import annotations

import math
import shutil

from .loops import realtime_run
from .recorder import _recorder_report, recorder_realtime

__all__ = ['SOAK_SAMPLE_PERIOD', 'SOAK_WARMUP', 'growth_per_message', 'late_per_minute',
           'soak']


#: [s] Period of the soak's resident-memory samples.
SOAK_SAMPLE_PERIOD = 10.0
#: [s] Start of the soak left out of the recorder's growth per message (its first chunks,
#: the allocator's and DDS's pools filling).
SOAK_WARMUP = 20.0


def growth_per_message(samples_mib, period: float, warmup: float, messages: int,
                       seconds: float) -> float | None:
    """Bytes the resident memory grew per message recorded after ``warmup``.

    Parameters
    ----------
    samples_mib : sequence of float
        Resident memory [MiB] every ``period`` [s], the first at the run's start.
    warmup : float >= 0
        [s] left out: the growth runs from the first sample at or after it to the last.
    messages : int
        Messages recorded over the run's ``seconds`` [s]; the window's share of them is
        taken at the run's mean rate.

    Returns
    -------
    float or None
        [B/message]; None with fewer than two samples after the warm-up or no messages.
    """
    first = math.ceil(warmup / period - 1e-9)
    if len(samples_mib) - first < 2 or messages <= 0 or seconds <= 0.0:
        return None
    window = (len(samples_mib) - 1 - first) * period
    grown = (samples_mib[-1] - samples_mib[first]) * 2 ** 20
    return grown / (messages * min(window / seconds, 1.0))


def late_per_minute(reports, steps: int, rate_hz: float) -> list[float]:
    """Share of late commands in each minute of a realtime run, from the simulator's
    cumulative ``(steps, late commands)`` reports (once a second): minute ``m`` spans steps
    ``[60 m rate, 60 (m + 1) rate)``, its ends taken at the reports next to them (the last
    minute may be shorter)."""
    points = sorted({(0, 0), *reports})
    per_minute = int(round(60.0 * rate_hz))
    shares = []
    for low in range(0, steps, per_minute):
        high = min(low + per_minute, steps)
        a = max((p for p in points if p[0] <= low), default=points[0])
        b = min((p for p in points if p[0] >= high), default=points[-1])
        shares.append((b[1] - a[1]) / (b[0] - a[0]) if b[0] > a[0] else 0.0)
    return shares


def soak(params_file: str, log_dir: str, seconds: float) -> tuple[list[str], dict, dict]:
    """Realtime at 1 kHz for ``seconds`` with sea_record beside the nodes: the resident memory
    of each process every ``SOAK_SAMPLE_PERIOD`` s, the late commands minute by minute, and
    whether the bag is complete (:func:`recorder_realtime`).

    Returns the lines, the numbers (bench JSON key ``soak``: ``rss_mib`` ``{process:
    [MiB, ...]}``, ``late_fraction_per_minute``, ``bag_complete``, ``seconds``,
    ``rss_period_s``, ``recorder_growth_bytes_per_message``: the recorder's resident memory
    growth after ``SOAK_WARMUP`` over the messages it recorded then, or None) and the CPU per
    step [us] of each process.
    """
    rate = 1000.0
    run = realtime_run(params_file, log_dir, rate, seconds, record=True, tag='soak',
                       rss_period=SOAK_SAMPLE_PERIOD)
    loss_lines, complete = recorder_realtime(run)
    shutil.rmtree(run['bag'], ignore_errors=True)
    late = late_per_minute(run['sim_reports'], run['steps'], rate)
    rss = run['rss_mib']
    counts, _ = _recorder_report(run['recorder_output'])
    messages = sum(written for _, written, _, _ in counts.values())
    per_message = growth_per_message(rss.get('recorder', []), SOAK_SAMPLE_PERIOD, SOAK_WARMUP,
                                     messages, seconds)
    lines = [f'soak: realtime {rate:g} Hz + sea_record, {seconds:g} s: {run["late"]} late of '
             f'{run["steps"]} steps ({100.0 * run["late_fraction"]:.3f} %); exit codes '
             f'{run["codes"]}',
             f'  resident memory (VmRSS every {SOAK_SAMPLE_PERIOD:g} s, '
             f'{len(rss["sim"])} samples):']
    for name, samples in rss.items():
        if samples:
            lines.append(f'    {name:10s} first {samples[0]:6.1f} MiB, last {samples[-1]:6.1f} '
                         f'MiB, max {max(samples):6.1f} MiB: growth '
                         f'{samples[-1] - samples[0]:+.1f} MiB')
    lines.append('  recorder growth after the first {:g} s: {} ({} messages recorded in the run)'
                 .format(SOAK_WARMUP, 'not measured (too short)' if per_message is None
                         else f'{per_message:+.3f} bytes per message', messages))
    lines.append(f'  late commands per minute: first {100.0 * late[0]:.3f} %, last '
                 f'{100.0 * late[-1]:.3f} % ({len(late)} minute{"s" if len(late) > 1 else ""}: '
                 + ' '.join(f'{100.0 * x:.3f}' for x in late) + ' %)')
    lines.append(f'  bag complete: {"yes" if complete else "NO"} (every step between the '
                 'simulator\'s first and last /diagnostics in the bag on each of its topics, '
                 'a controller_state for every controller tick)')
    lines += loss_lines[1:]
    return lines, {'seconds': seconds, 'rss_period_s': SOAK_SAMPLE_PERIOD, 'rss_mib': rss,
                   'late_fraction_per_minute': late, 'bag_complete': complete,
                   'recorder_growth_bytes_per_message': per_message}, \
        run['cpu_per_step_us']
