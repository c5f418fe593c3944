"""Interaction metrics of Figs. 8-9: a person moves the output while the SEA renders an impedance.

In the paper's interaction experiments (Section III-C and III-D) a person moves a lever at the
actuator output while the controller renders an impedance (Kpi, Kdi): Fig. 8's transparency
(Kpi = Kdi = 0, :func:`felt_torque_metrics`) and Fig. 9's virtual spring (Kpi = 100 N*m/rad,
:func:`loop_width_at_zero`, :func:`stiffness_fit`). :func:`hand_loop_prediction` predicts
either from the linear closed-loop model theta_L / tau_ext (eq. (14)) and the simulator's hand.
All functions are vectorized numpy (no Python loop over samples) and use SI units: positions
[rad], velocities [rad/s], torques [N*m], times [s], frequencies [Hz].
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np
import scipy.linalg

__all__ = ['loop_width_at_zero', 'stiffness_fit', 'peak_abs', 'felt_torque_metrics',
           'hand_loop_prediction', 'DEFAULT_BAND_FRACTION']

#: Default half-width of the Schmitt-trigger band of :func:`loop_width_at_zero`, as a fraction
#: of the peak-to-peak position.
DEFAULT_BAND_FRACTION = 1e-3


def _vector(name: str, values, length: int | None = None) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1:
        raise ValueError(f'{name} must be one-dimensional, got shape {array.shape}')
    if length is not None and array.size != length:
        raise ValueError(f'{name} has {array.size} samples, expected {length} '
                         '(one per position sample)')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} contains non-finite values')
    return array


def _crossings(x: np.ndarray, band: float, *companions: np.ndarray):
    """Crossings of ``x`` through 0 that pass from one side of ``[-band, band]`` to the other.

    A Schmitt trigger: the state is +1 after ``x > band``, -1 after ``x < -band``, unchanged
    inside the band (undefined before the first sample outside it). A crossing is a change of
    state; it happened between the last sample outside the band in the old state and the first
    one in the new state. Within that stretch ``x`` changes sign at least once (more when noise
    chatters around 0); each companion array is interpolated linearly at every sign change of
    the stretch and the interpolated values are averaged.

    Returns
    -------
    direction : ndarray of int
        +1 for a crossing while ``x`` increases, -1 while it decreases, in time order.
    values : list of ndarray
        One array per companion: its value at each crossing.
    """
    n = x.size
    state = np.where(x > band, 1, np.where(x < -band, -1, 0))
    index = np.arange(n)
    last_out = np.maximum.accumulate(np.where(state != 0, index, -1))
    filled = np.where(last_out >= 0, state[np.maximum(last_out, 0)], 0)
    # State changes between consecutive samples, both with a defined state.
    change = np.flatnonzero((filled[:-1] != 0) & (filled[1:] != filled[:-1])) + 1
    direction = filled[change]
    begin = last_out[change - 1]             # last sample outside the band before the change
    end = change                             # first sample outside the band after it
    positive = x > 0.0
    raw = np.flatnonzero(positive[:-1] != positive[1:])   # sign change between raw, raw + 1
    lo = np.searchsorted(raw, begin, side='left')
    hi = np.searchsorted(raw, end - 1, side='right')       # raw in [begin, end - 1]
    count = hi - lo                                        # >= 1: x changes sign in there
    x0 = x[raw]
    x1 = x[raw + 1]
    fraction = x0 / (x0 - x1)                              # x0, x1 of opposite sign: no 0/0
    values = []
    for companion in companions:
        at_raw = companion[raw] + fraction * (companion[raw + 1] - companion[raw])
        cumulative = np.concatenate(([0.0], np.cumsum(at_raw)))
        values.append((cumulative[hi] - cumulative[lo]) / np.maximum(count, 1))
    return direction, values


def _band(position: np.ndarray, band: float | None) -> float:
    if band is None:
        return DEFAULT_BAND_FRACTION * float(np.ptp(position)) if position.size else 0.0
    band = float(band)
    if not (math.isfinite(band) and band >= 0.0):
        raise ValueError(f'band = {band!r} rad must be finite and >= 0')
    return band


def loop_width_at_zero(position, torque, centre: float = 0.0,
                       band: float | None = None) -> dict[str, Any]:
    """Width of a torque-position loop where the position passes ``centre`` (Fig. 9).

    In Fig. 9 the torque is the external load cell's against the output position, and the
    width at zero position is 11 N*m without the DOB, 5 N*m with it (the paper).

    Parameters
    ----------
    position : array_like, shape (n,)
        Output position theta_L [rad], in time order.
    torque : array_like, shape (n,)
        Torque at the same samples [N*m], e.g. the external load cell's tau_ext (positive
        along theta_L).
    centre : float
        Position whose crossings are measured [rad]; 0 for the paper's "width at zero".
    band : float >= 0, optional
        Half-width of the hysteresis band around ``centre`` [rad]: the position must pass from
        below ``centre - band`` to above ``centre + band`` (or back) for a crossing to count,
        so sensor noise chattering around the centre adds none. Default
        :data:`DEFAULT_BAND_FRACTION` (1e-3) times the peak-to-peak position.

    Returns
    -------
    dict
        ``width_N_m`` : float or None
            Mean torque at the crossings while the position increases minus the mean torque
            at the crossings while it decreases [N*m]. Positive for a dissipative loop (the
            torque leads, as a damper's: tau = Kpi theta + Kdi omega gives 2 Kdi |omega|);
            see Notes.
        ``increasing_crossings``, ``decreasing_crossings`` : int
            Number of crossings of each direction.
        ``torque_range_N_m`` : float or None
            Largest minus smallest torque over all crossings [N*m] (with one crossing each
            way, the absolute width).
        ``band_rad`` : float
            The band used [rad].

        The two torque values are None unless there is at least one crossing of each
        direction.

    Notes
    -----
    Sign convention of the width: with the actuator rendering tau_ext = Kpi theta_L + Kdi
    omega_L, the torque is higher while the position increases (omega_L > 0) than while it
    decreases, so ``width = mean torque at increasing crossings - mean torque at decreasing
    crossings = 2 Kdi |omega_L|`` is positive. A positive width is a loop traversed clockwise
    in the (position, torque) plane, whose area ``\\oint tau_ext d theta_L`` is the energy the
    hand puts into (and the actuator dissipates) per cycle; a negative width is a loop that
    gives energy back to the hand.

    Notes
    -----
    The torque at a crossing is interpolated linearly between the two samples around the sign
    change of ``position - centre``; when noise makes the position change sign several times
    on its way through the band, the interpolated torques of those sign changes are averaged.

    Raises
    ------
    ValueError
        If the arrays are not one-dimensional, differ in length or are not finite, or
        ``band`` is negative.
    """
    position = _vector('position', position)
    torque = _vector('torque', torque, position.size)
    band = _band(position, band)
    x = position - float(centre)
    if x.size < 2:
        direction, (at_crossing,) = np.zeros(0, dtype=int), (np.zeros(0),)
    else:
        direction, (at_crossing,) = _crossings(x, band, torque)
    increasing = at_crossing[direction > 0]
    decreasing = at_crossing[direction < 0]
    result: dict[str, Any] = {
        'width_N_m': None,
        'increasing_crossings': int(increasing.size),
        'decreasing_crossings': int(decreasing.size),
        'torque_range_N_m': None,
        'band_rad': band,
    }
    if increasing.size and decreasing.size:
        result['width_N_m'] = float(increasing.mean() - decreasing.mean())
        result['torque_range_N_m'] = float(np.ptp(at_crossing))
    return result


def stiffness_fit(position, torque) -> dict[str, float | None]:
    """Least-squares line ``torque = stiffness * position + offset`` (Fig. 9's rendered stiffness).

    The ideal stiffness is the rendered Kpi.

    Parameters
    ----------
    position : array_like, shape (n,)
        Output position [rad].
    torque : array_like, shape (n,)
        Torque at the same samples [N*m].

    Returns
    -------
    dict
        ``stiffness_N_m_per_rad`` : slope [N*m/rad]; ``offset_N_m`` : intercept [N*m];
        ``r_squared`` : coefficient of determination [-] (None when the torque is constant).

    Raises
    ------
    ValueError
        If the arrays differ in length or are not finite, or there are fewer than two
        distinct positions.
    """
    position = _vector('position', position)
    torque = _vector('torque', torque, position.size)
    if position.size < 2 or np.ptp(position) == 0.0:
        raise ValueError('stiffness_fit needs at least two distinct positions')
    offset, slope = np.polynomial.polynomial.polyfit(position, torque, 1)
    residual = torque - (offset + slope * position)
    spread = float(np.sum((torque - torque.mean()) ** 2))
    r_squared = None if spread == 0.0 else float(1.0 - np.sum(residual ** 2) / spread)
    return {'stiffness_N_m_per_rad': float(slope), 'offset_N_m': float(offset),
            'r_squared': r_squared}


def peak_abs(signal) -> float:
    """Largest magnitude of ``signal`` (same unit as the signal, e.g. N*m).

    Raises
    ------
    ValueError
        If the signal is empty, not one-dimensional or not finite.
    """
    signal = _vector('signal', signal)
    if signal.size == 0:
        raise ValueError('peak_abs of an empty signal')
    return float(np.max(np.abs(signal)))


def _frequency_from_crossings(time: np.ndarray, position: np.ndarray) -> float | None:
    """Frequency [Hz] from the crossing times of the position through its mid-range."""
    if position.size < 2 or np.ptp(position) == 0.0:
        return None
    centre = 0.5 * (position.max() + position.min())
    x = position - centre
    direction, (times,) = _crossings(x, DEFAULT_BAND_FRACTION * float(np.ptp(position)), time)
    cycles = 0
    span = 0.0
    for sign in (1, -1):                # two directions, not a loop over samples
        same = times[direction == sign]
        if same.size >= 2:
            cycles += same.size - 1
            span += float(same[-1] - same[0])
    if cycles and span > 0.0:
        return cycles / span
    if times.size == 2 and times[1] > times[0]:
        return 0.5 / float(times[1] - times[0])    # one crossing each way: half a period
    return None


def felt_torque_metrics(time, position, torque) -> dict[str, float | None]:
    """What the person feels in Fig. 8's transparency test, and how they moved the output.

    Parameters
    ----------
    time : array_like, shape (n,)
        Sample times [s], increasing.
    position : array_like, shape (n,)
        Output position [rad].
    torque : array_like, shape (n,)
        Torque felt at the output (external load cell) [N*m].

    Returns
    -------
    dict
        ``peak_abs_torque_N_m`` : largest |torque| [N*m] (the paper: 4.8 without the DOB,
        1.0 with it);
        ``rms_torque_N_m`` : root mean square of the torque samples [N*m];
        ``position_amplitude_rad`` : half the peak-to-peak position [rad];
        ``frequency_hz`` : dominant frequency of the position [Hz], from its crossings of its
        mid-range (same-direction crossings one period apart; with only one crossing each way,
        twice their distance); None with fewer than two crossings.

    Raises
    ------
    ValueError
        If the arrays are empty, differ in length, are not finite or time does not increase.
    """
    time = _vector('time', time)
    position = _vector('position', position, time.size)
    torque = _vector('torque', torque, time.size)
    if time.size == 0:
        raise ValueError('felt_torque_metrics needs at least one sample')
    if np.any(np.diff(time) <= 0.0):
        raise ValueError('time must increase strictly')
    return {
        'peak_abs_torque_N_m': peak_abs(torque),
        'rms_torque_N_m': float(np.sqrt(np.mean(torque ** 2))),
        'position_amplitude_rad': 0.5 * float(np.ptp(position)),
        'frequency_hz': _frequency_from_crossings(time, position),
    }


def _balanced_state_space(system) -> control.StateSpace:
    """Continuous SISO state space of ``system``, balanced by a diagonal similarity.

    A transfer function with coefficients over many decades (eq. 14: about 17) becomes a
    companion form whose entries span as many; balancing (LAPACK gebal, no permutation)
    brings rows and columns to similar norms, which the eigenvalues and the matrix
    exponential of the simulation are better conditioned with.
    """
    if not isinstance(system, (control.TransferFunction, control.StateSpace)):
        raise ValueError('closed_loop_tf must be a python-control TransferFunction or '
                         f'StateSpace, got {type(system).__name__}')
    if system.ninputs != 1 or system.noutputs != 1:
        raise ValueError(f'closed_loop_tf must be SISO (theta_L / tau_ext), got '
                         f'{system.noutputs}x{system.ninputs}')
    if not system.isctime():             # continuous, or a static gain (dt = None)
        raise ValueError('closed_loop_tf must be a continuous-time system (dt = 0)')
    if isinstance(system, control.TransferFunction):
        num = np.trim_zeros(np.atleast_1d(np.asarray(system.num[0][0], dtype=float)), 'f')
        den = np.trim_zeros(np.atleast_1d(np.asarray(system.den[0][0], dtype=float)), 'f')
        if den.size == 0:
            raise ValueError('closed_loop_tf has a zero denominator')
        if num.size > den.size:
            raise ValueError('closed_loop_tf is improper (more zeros than poles)')
    ss = control.ss(system)
    a = np.asarray(ss.A, dtype=float)
    b = np.asarray(ss.B, dtype=float)
    c = np.asarray(ss.C, dtype=float)
    d = np.asarray(ss.D, dtype=float)
    if a.size:
        a, (scale, _) = scipy.linalg.matrix_balance(a, permute=False, separate=True)
        b = b / scale[:, None]
        c = c * scale[None, :]
    return control.ss(a, b, c, d)


def _check_stable(a: np.ndarray, tolerance: float = 1e-6) -> None:
    poles = np.linalg.eigvals(a) if a.size else np.zeros(0, dtype=complex)
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    origin = np.abs(poles) <= tolerance * scale       # a free load nothing holds: marginal
    bad = (poles.real >= -tolerance * scale) & ~origin
    if np.any(bad):
        worst = complex(poles[bad][np.argmax(poles[bad].real)])
        raise ValueError(
            f'the closed loop with the hand is unstable: pole at {worst.real:.4g} '
            f'{worst.imag:+.4g}j rad/s, not in the open left half-plane (only poles at '
            f's = 0, a free load, are accepted); no bounded interaction to predict')


def hand_loop_prediction(closed_loop_tf, hand_stiffness: float, hand_damping: float,
                         amplitude: float, frequency_hz: float, start: float,
                         times) -> dict[str, np.ndarray]:
    """Linear prediction of a Fig. 8/9 experiment: the hand closes the loop around eq. (14).

    Parameters
    ----------
    closed_loop_tf : control.TransferFunction or control.StateSpace
        Continuous closed-loop response G(s) = theta_L / tau_ext [rad/(N*m)] of the actuator
        rendering its impedance, e.g.
        ``ClosedLoopModel(plant, config, derivative_filters=True).external_torque_response()``
        (eq. 14). It may have poles at s = 0 (Kpi = Kdi = 0: a free inertia behind the
        torque loop) or even be unstable on its own; only the loop with the hand must be
        stable. Strictly proper when ``hand_damping`` > 0 (the hand's damper needs omega_L =
        s G tau_ext).
    hand_stiffness : float >= 0
        Hand stiffness K_h [N*m/rad].
    hand_damping : float >= 0
        Hand damping B_h [N*m*s/rad].
    amplitude : float
        Amplitude A of the hand trajectory [rad].
    frequency_hz : float >= 0
        Frequency f of the hand trajectory [Hz].
    start : float
        Time t_start the hand grips the output [s]; before it the hand exerts no torque and
        the actuator rests at zero. A sample within 1e-6 sample periods of it counts as at
        it (``arange`` grids do not hit decimal times exactly).
    times : array_like, shape (n,)
        Equally spaced sample times [s] of the prediction.

    Returns
    -------
    dict
        ``position`` : theta_L [rad]; ``external_torque`` : tau_ext = K_h (theta_h - theta_L)
        + B_h (omega_h - omega_L) [N*m], the load cell's reading, positive along theta_L;
        ``hand_position`` : theta_h [rad]. Arrays of shape (n,).

    Raises
    ------
    ValueError
        If the loop with the hand is unstable (the message gives the pole), the system is not
        a continuous SISO proper system (strictly proper with hand damping), a parameter is
        out of range or ``times`` is not equally spaced.

    Notes
    -----
    The person is modelled as the simulator's hand (``environment.hand_*`` of
    :mod:`sea_core.actuator`): a spring-damper K_h, B_h pulling the output toward the
    trajectory theta_h(t) = A sin(2 pi f (t - t_start)) from t_start on, no torque before.
    The torque it exerts, tau_ext = K_h (theta_h - theta_L) + B_h (omega_h - omega_L), is
    what an external load cell reads, positive along theta_L.

    With H(s) = K_h + B_h s, theta_L = G H / (1 + G H) theta_h and tau_ext = H / (1 + G H)
    theta_h. H is improper, so it is not formed as a transfer function: G is realised as a
    (balanced) state space ``x' = A x + B tau``, ``theta_L = C x + D tau``, whose velocity is
    ``omega_L = C A x + C B tau`` (D = 0); the hand is a static feedback of
    ``[theta_h - theta_L, omega_h - omega_L]`` through ``[K_h, B_h]``, with theta_h and its
    exact derivative omega_h as the two inputs. The loop is closed in state space (no
    polynomial products, so no near-cancelling pole/zero pairs) and simulated from rest by
    ``control.forced_response`` (exact for inputs linear between samples) on a grid of the
    spacing of ``times`` that begins at ``start``; the outputs are read at ``times`` by linear
    interpolation, which is the identity when ``start`` lies on the grid of ``times``.
    """
    k_h = float(hand_stiffness)
    b_h = float(hand_damping)
    amp = float(amplitude)
    freq = float(frequency_hz)
    t0 = float(start)
    for name, value in (('hand_stiffness', k_h), ('hand_damping', b_h),
                        ('frequency_hz', freq)):
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f'{name} = {value!r} must be finite and >= 0')
    for name, value in (('amplitude', amp), ('start', t0)):
        if not math.isfinite(value):
            raise ValueError(f'{name} = {value!r} must be finite')
    times = _vector('times', times)
    if times.size < 2:
        raise ValueError('times needs at least two samples')
    step = np.diff(times)
    dt = float(times[-1] - times[0]) / (times.size - 1)
    if dt <= 0.0 or not np.allclose(step, dt, rtol=1e-6, atol=0.0):
        raise ValueError('times must be equally spaced and increasing')

    g = _balanced_state_space(closed_loop_tf)
    a, b, c, d = (np.asarray(m, dtype=float) for m in (g.A, g.B, g.C, g.D))
    d0 = float(d[0, 0])
    if b_h != 0.0 and d0 != 0.0:
        raise ValueError('closed_loop_tf must be strictly proper when hand_damping > 0 '
                         '(omega_L = s G tau_ext would be improper)')
    # Outputs y = [theta_L, omega_L] = Cy x + Dy tau.
    cy = np.vstack([c, c @ a]) if a.size else np.zeros((2, 0))
    dy = np.array([d0, float((c @ b)[0, 0]) if a.size else 0.0])
    gains = np.array([k_h, b_h])
    # tau = gains . (u - Cy x - Dy tau)  =>  tau = (gains . u - gains Cy x) / (1 + gains . Dy)
    loop = 1.0 + float(gains @ dy)
    if abs(loop) < 1e-12:
        raise ValueError('the loop with the hand is singular (1 + H G(inf) = 0)')
    k_u = gains[None, :] / loop                   # tau = k_u u + k_x x
    k_x = -(gains @ cy)[None, :] / loop
    a_cl = a + b @ k_x
    _check_stable(a_cl)
    b_cl = b @ k_u
    c_cl = np.vstack([c + d0 * k_x, k_x])         # theta_L, tau_ext
    d_cl = np.vstack([d0 * k_u, k_u])
    closed = control.ss(a_cl, b_cl, c_cl, d_cl)

    w = 2.0 * math.pi * freq
    gripped = times >= t0 - 1e-6 * dt           # a start on the grid, up to rounding
    theta_h = np.where(gripped, amp * np.sin(w * (times - t0)), 0.0)
    position = np.zeros(times.size)
    torque = np.zeros(times.size)
    if np.any(gripped):
        # Simulate on a grid of the same spacing that begins exactly at the grip, so the
        # onset (omega_h jumps from 0 to A w) is not smeared over the sample before it,
        # then read the outputs at the requested times (the same grid when start is on it).
        steps = int(math.ceil((times[-1] - t0) / dt - 1e-6)) + 1
        grid = t0 + dt * np.arange(max(steps, 1) + 1)
        phase = w * (grid - t0)
        inputs = np.vstack([amp * np.sin(phase), amp * w * np.cos(phase)])
        response = control.forced_response(closed, grid, inputs)
        outputs = np.asarray(response.outputs, dtype=float).reshape(2, -1)
        at = np.maximum(times[gripped], t0)
        position[gripped] = np.interp(at, grid, outputs[0])
        torque[gripped] = np.interp(at, grid, outputs[1])
    return {'position': position, 'external_torque': torque, 'hand_position': theta_h}
