"""Stability and passivity of the closed loop over many impedance gain sets (Kpi, Kdi) at once.

The gains enter the closed loop once, through I(s) = Kpi + Kdi D(s): the denominator of
(14)-(15) is affine in them and the numerator of (14) does not depend on them
(:meth:`~sea_core.model.ClosedLoopModel.denominator_terms`), and the discrete loop's state
matrix is a fixed matrix plus a rank-one term linear in them. So a batch of gain sets costs
array arithmetic: a batch Routh-Hurwitz test for the continuous verdict (companion-matrix
eigenvalues where it cannot decide), batch eigenvalues for poles, and Re Z(jw) of the
driving-point impedance as three curves combined per gain set. Verdicts follow
:meth:`ClosedLoopModel.stability` and :func:`~sea_core.model.discrete_stability`, which the
controller node uses to refuse a gain set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .filters import tustin
from .model import ClosedLoopModel, dob_filter, filtered_derivative, pn_inverse
from .params import ControllerConfig
from .plant import state_space

__all__ = ['STABLE', 'MARGINAL', 'UNSTABLE', 'VERDICTS', 'GainMapModel', 'batch_roots',
           'classify_poles', 'continuous_poles', 'continuous_verdicts', 'discrete_poles',
           'discrete_verdicts', 'impedance_real_parts', 'passivity', 'gain_map',
           'DEFAULT_BAND', 'DEFAULT_BAND_POINTS']

#: Verdict codes of the batch functions; ``VERDICTS[code]`` is the name
#: :meth:`ClosedLoopModel.stability` returns.
STABLE, MARGINAL, UNSTABLE = 0, 1, 2
VERDICTS = ('stable', 'marginal', 'unstable')

#: Default passivity band [rad/s] and its log-spaced grid size.
DEFAULT_BAND = (0.1, 1.0e4)
DEFAULT_BAND_POINTS = 1000

_CHUNK = 8192     # gain sets per batch eigenvalue call: an (M, n, n) stack under 10 MB


@dataclass(frozen=True)
class GainMapModel:
    """What every gain set of a map shares: one configuration (its Kpi, Kdi unused), one DOB case.

    Attributes
    ----------
    config : ControllerConfig
        Torque gains, wq, filters, rate and the nominal plant (also the plant of the loop, as
        the controller node's check has it).
    dob : bool
        DOB in the loop.
    den_terms : ndarray, shape (3, n + 1)
        ``fixed, kpi, kdi``: the continuous denominator is ``fixed + Kpi kpi + Kdi kdi``.
    num_ext : ndarray
        Numerator of (14), theta_L / tau_ext (independent of Kpi, Kdi).
    discrete_fixed : ndarray, shape (m, m)
        Discrete closed-loop state matrix at Kpi = Kdi = 0.
    discrete_kpi, discrete_kdi : ndarray, shape (m, m)
        Its rank-one parts per unit of Kpi and Kdi.
    """

    config: ControllerConfig
    dob: bool
    den_terms: np.ndarray
    num_ext: np.ndarray
    discrete_fixed: np.ndarray
    discrete_kpi: np.ndarray
    discrete_kdi: np.ndarray

    @classmethod
    def build(cls, config: ControllerConfig, dob: bool) -> 'GainMapModel':
        """Precompute the continuous polynomials and the discrete matrices of one case."""
        model = ClosedLoopModel(config.nominal, config, dob=dob, derivative_filters=True)
        terms = np.array(model.denominator_terms())
        leading = np.argmax(np.any(terms != 0.0, axis=0))
        terms = terms[:, leading:]
        if terms[0, 0] == 0.0:
            raise ValueError('the denominator of (14)-(15) at Kpi = Kdi = 0 has a lower degree '
                             'than with gains: not handled')
        fixed, kpi, kdi = _discrete_parts(config, dob)
        return cls(config, bool(dob), terms, model.external_torque_response().num[0][0],
                   fixed, kpi, kdi)


def _gains(Kpi, Kdi) -> tuple[np.ndarray, np.ndarray]:
    Kpi, Kdi = np.broadcast_arrays(np.asarray(Kpi, dtype=float), np.asarray(Kdi, dtype=float))
    Kpi, Kdi = Kpi.ravel(), Kdi.ravel()
    for name, values in (('Kpi', Kpi), ('Kdi', Kdi)):
        bad = ~np.isfinite(values) | (values < 0.0)
        if np.any(bad):
            raise ValueError(f'{name} = {float(values[bad][0])!r} must be finite and >= 0')
    return Kpi, Kdi


# -- continuous time ------------------------------------------------------------------------------

def batch_roots(coefficients: np.ndarray) -> np.ndarray:
    """Roots of many polynomials of one length, each as :func:`~sea_core.model.scaled_roots`
    finds them.

    Parameters
    ----------
    coefficients : ndarray, shape (M, n + 1)
        One polynomial per row, highest power first, nonzero leading coefficient.

    Returns
    -------
    ndarray, shape (M, n), complex
        Roots; exact trailing zeros give roots exactly at the origin.
    """
    coefficients = np.asarray(coefficients, dtype=float)
    count, width = coefficients.shape
    roots = np.zeros((count, width - 1), dtype=complex)
    # Degree of each row once the exact roots at the origin (trailing zeros) are split off.
    degree = width - 1 - np.argmax(coefficients[:, ::-1] != 0.0, axis=1)
    for n in np.unique(degree):
        if n == 0:
            continue
        rows = np.flatnonzero(degree == n)
        core = coefficients[rows, :n + 1]
        # s = w0 x balances first and last coefficient (the coefficients span many decades).
        w0 = (np.abs(core[:, -1]) / np.abs(core[:, 0])) ** (1.0 / n)
        scaled = core * w0[:, None] ** np.arange(n, -1, -1, dtype=float)
        scaled /= np.max(np.abs(scaled), axis=1, keepdims=True)
        companion = np.zeros((len(rows), n, n))
        companion[:, 0, :] = -scaled[:, 1:] / scaled[:, :1]     # np.roots' companion
        companion[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        for start in range(0, len(rows), _CHUNK):
            part = slice(start, start + _CHUNK)
            roots[rows[part], :n] = np.linalg.eigvals(companion[part]) * w0[part, None]
    return roots


def classify_poles(poles: np.ndarray, tolerance: float = 1e-6) -> np.ndarray:
    """Verdict codes of :meth:`ClosedLoopModel.stability`, one per row of ``poles`` [rad/s]."""
    magnitude = np.abs(poles)
    scale = np.maximum(1.0, magnitude.max(axis=1, initial=0.0))[:, None]
    origin = magnitude <= tolerance * scale
    rhp = (poles.real >= -tolerance * scale) & ~origin
    return np.where(rhp.any(axis=1), UNSTABLE, np.where(origin.any(axis=1), MARGINAL, STABLE))


def _coefficients(model: GainMapModel, Kpi: np.ndarray, Kdi: np.ndarray) -> np.ndarray:
    fixed, kpi, kdi = model.den_terms
    return fixed + Kpi[:, None] * kpi + Kdi[:, None] * kdi


def continuous_poles(model: GainMapModel, Kpi, Kdi) -> np.ndarray:
    """Closed-loop poles of (14)-(15) with the derivative filters, per gain set.

    Parameters
    ----------
    model : GainMapModel
    Kpi : array_like, >= 0
        Impedance stiffness [N*m/rad], broadcast against ``Kdi``.
    Kdi : array_like, >= 0
        Impedance damping [N*m*s/rad].

    Returns
    -------
    ndarray, shape (M, n), complex
        Poles [rad/s], M gain sets (the broadcast gains, flattened).
    """
    Kpi, Kdi = _gains(Kpi, Kdi)
    return batch_roots(_coefficients(model, Kpi, Kdi))


def _hurwitz(coefficients: np.ndarray) -> np.ndarray:
    """True per row when every root lies in the open left half-plane (Routh's first column
    all of one sign; a zero there, a root on or across the axis, is False)."""
    n = coefficients.shape[1] - 1
    width = n // 2 + 1
    upper = np.zeros((len(coefficients), width))
    lower = np.zeros((len(coefficients), width))
    upper[:, :len(coefficients[0, 0::2])] = coefficients[:, 0::2]
    lower[:, :len(coefficients[0, 1::2])] = coefficients[:, 1::2]
    sign = np.sign(upper[:, 0])
    ok = sign != 0.0
    with np.errstate(divide='ignore', invalid='ignore'):
        for _ in range(n):
            ok &= np.sign(lower[:, 0]) == sign
            ratio = upper[:, :1] / lower[:, :1]
            following = np.zeros_like(upper)
            following[:, :-1] = upper[:, 1:] - ratio * lower[:, 1:]
            upper, lower = lower, following
    return ok & np.isfinite(upper[:, 0])


def _taylor_shift(coefficients: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """Coefficients of p(s + shift) per row: p_k (s + h)^(n-k) adds p_k C(n-k, d) h^d to
    the coefficient d places further down."""
    n = coefficients.shape[1] - 1
    out = coefficients.copy()
    power = np.ones_like(shift)
    for d in range(1, n + 1):
        power = power * shift
        k = np.arange(n + 1 - d)
        binomial = np.array([math.comb(n - j, d) for j in k], dtype=float)
        out[:, d:] += coefficients[:, :n + 1 - d] * binomial * power[:, None]
    return out


def continuous_verdicts(model: GainMapModel, Kpi, Kdi,
                        tolerance: float = 1e-6) -> np.ndarray:
    """Verdict codes (STABLE, MARGINAL, UNSTABLE) of :meth:`ClosedLoopModel.stability`.

    A stable verdict needs every pole off the origin with Re s < -tolerance * scale, scale =
    max(1, largest |pole|). Two Routh-Hurwitz tests decide that for nearly every gain set:
    on p(s - sigma) and on p(s + sigma), with ``sigma = tolerance * max(1, B)`` and B
    Fujiwara's bound on the largest |pole| (B >= scale). Roots between the two lines
    (within sigma of the imaginary axis) are left to the eigenvalues, as the model does.

    Parameters
    ----------
    model : GainMapModel
    Kpi, Kdi : array_like, >= 0
        Gains [N*m/rad], [N*m*s/rad], broadcast together.
    tolerance : float
        As :meth:`ClosedLoopModel.stability`.

    Returns
    -------
    ndarray of int, shape (M,)
    """
    Kpi, Kdi = _gains(Kpi, Kdi)
    coefficients = _coefficients(model, Kpi, Kdi)
    width = coefficients.shape[1]
    degree = width - 1 - np.argmax(coefficients[:, ::-1] != 0.0, axis=1)
    verdict = np.full(len(Kpi), -1)
    for n in np.unique(degree):
        rows = np.flatnonzero(degree == n)
        core = coefficients[rows, :n + 1]
        if n == 0:      # every root at the origin
            verdict[rows] = MARGINAL
            continue
        # Balance as batch_roots does, so that the table works on numbers near 1.
        w0 = (np.abs(core[:, -1]) / np.abs(core[:, 0])) ** (1.0 / n)
        scaled = core * w0[:, None] ** np.arange(n, -1, -1, dtype=float)
        scaled /= np.max(np.abs(scaled), axis=1, keepdims=True)
        ratios = np.abs(scaled[:, 1:] / scaled[:, :1])
        bound = 2.0 * np.max(ratios ** (1.0 / np.arange(1, n + 1)), axis=1) * w0
        sigma = tolerance * np.maximum(1.0, bound) / w0     # in the scaled variable x
        clear_left = _hurwitz(_taylor_shift(scaled, -sigma))
        clear_right = ~_hurwitz(_taylor_shift(scaled, sigma))
        decided = np.where(clear_left, MARGINAL if n < width - 1 else STABLE,
                           np.where(clear_right, UNSTABLE, -1))
        verdict[rows] = decided
    undecided = np.flatnonzero(verdict < 0)
    if undecided.size:
        verdict[undecided] = classify_poles(batch_roots(coefficients[undecided]), tolerance)
    return verdict


# -- passivity ------------------------------------------------------------------------------------

def impedance_real_parts(model: GainMapModel, omega) -> np.ndarray:
    """Re Z(jw) of the driving-point impedance as three curves, Z = 1 / (jw G_ext(jw)).

    G_ext is theta_L / tau_ext of (14) with the derivative filters, so Z = den / (jw num_ext)
    and, den being affine in the gains, ``Re Z = r[0] + Kpi r[1] + Kdi r[2]``.

    Parameters
    ----------
    omega : array_like, > 0
        Frequencies [rad/s], any shape.

    Returns
    -------
    ndarray, shape (3,) + omega.shape
        r[0] [N*m*s/rad], r[1] per unit Kpi [s], r[2] per unit Kdi [-].
    """
    s = 1j * np.asarray(omega, dtype=float)
    base = s * np.polyval(model.num_ext, s)
    return np.stack([(np.polyval(term, s) / base).real for term in model.den_terms])


def passivity(model: GainMapModel, Kpi, Kdi, band: tuple[float, float] = DEFAULT_BAND,
              points: int = DEFAULT_BAND_POINTS, refine: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Smallest Re Z(jw) over a band and where it is, per gain set.

    Parameters
    ----------
    model : GainMapModel
    Kpi, Kdi : array_like, >= 0
        Gains [N*m/rad], [N*m*s/rad], broadcast together.
    band : (float, float)
        Lowest and highest frequency [rad/s], 0 < low < high.
    points : int >= 2
        Log-spaced grid points over the band.
    refine : int >= 0
        Rounds of a 33-point log grid between the neighbours of the minimum found so far.

    Returns
    -------
    min_re_z : ndarray, shape (M,)
        [N*m*s/rad].
    frequency : ndarray, shape (M,)
        Where it occurs [rad/s].
    """
    Kpi, Kdi = _gains(Kpi, Kdi)
    low, high = band
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low < high):
        raise ValueError(f'band = ({low!r}, {high!r}) rad/s must satisfy 0 < low < high')
    if int(points) != points or points < 2:
        raise ValueError(f'points = {points!r} must be an integer >= 2')
    omega = np.logspace(math.log10(low), math.log10(high), int(points))
    r0, r1, r2 = impedance_real_parts(model, omega)
    best = np.empty(len(Kpi))
    where = np.empty(len(Kpi))
    step = 512
    for start in range(0, len(Kpi), step):
        part = slice(start, start + step)
        values = r0 + Kpi[part, None] * r1 + Kdi[part, None] * r2
        index = np.argmin(values, axis=1)
        best[part] = values[np.arange(len(index)), index]
        where[part] = omega[index]
    ratio = (high / low) ** (1.0 / (points - 1))
    for _ in range(refine):
        lo = np.maximum(where / ratio, low)
        hi = np.minimum(where * ratio, high)
        local = np.clip(np.exp(np.linspace(np.log(lo), np.log(hi), 33, axis=1)), low, high)
        r0, r1, r2 = impedance_real_parts(model, local)
        values = r0 + Kpi[:, None] * r1 + Kdi[:, None] * r2
        index = np.argmin(values, axis=1)
        candidate = values[np.arange(len(index)), index]
        better = candidate < best
        best = np.where(better, candidate, best)
        where = np.where(better, local[np.arange(len(index)), index], where)
        ratio = ratio ** (2.0 / 32.0)
    return best, where


# -- discrete time --------------------------------------------------------------------------------

def _canonical(b: np.ndarray, a: np.ndarray):
    """Controllable canonical form (scipy.signal.tf2ss's) of b/a, equal lengths, a[0] = 1."""
    n = len(a) - 1
    A = np.zeros((n, n))
    B = np.zeros(n)
    if n:
        A[0, :] = -a[1:]
        A[1:, :-1] = np.eye(n - 1)
        B[0] = 1.0
    return A, B, b[1:] - b[0] * a[1:], b[0]


def _discrete_parts(config: ControllerConfig, dob: bool):
    """State matrix of the loop of :func:`~sea_core.model.discrete_loop` as fixed + rank one.

    The same blocks: the nominal plant sampled with a zero-order hold (current input), the
    controller's blocks by Tustin. Every signal of a tick is a row over the state vector plus
    one extra column, the impedance torque tau_imp (I's output), which enters linearly;
    I's output row is linear in (Kpi, Kdi) for its fixed denominator.
    """
    dt = config.period
    a_c, b_c, c_c = state_space(config.nominal)
    block = np.zeros((5, 5))
    block[:4, :4] = a_c
    block[:4, 4] = b_c[:, 0]
    phi = scipy.linalg.expm(block * dt)
    ad, bd = phi[:4, :4], phi[:4, 4]
    wf = 2.0 * math.pi * config.derivative_cutoff_hz
    n_d, d_d = filtered_derivative(wf)
    b_kpi, a_i = tustin(d_d, d_d, dt)
    b_kdi, _ = tustin(n_d, d_d, dt)
    blocks = {'I': _canonical(np.zeros_like(a_i), a_i),
              'T': _canonical(*tustin(np.polyadd(config.Kpt * d_d, config.Kdt * n_d), d_d, dt))}
    if dob:
        n_p, d_p = pn_inverse(config.nominal, config.Kpt, config.Kdt)
        n_q, d_q = dob_filter(config.wq)
        blocks['PQ'] = _canonical(*tustin(np.polymul(n_p, n_q), np.polymul(d_p, d_q), dt))
        b_q, a_q = tustin(n_q, d_q, dt)
        den = a_q - b_q
        # 1 / (1 - Q): the controller's exact solve of tau_d through Q's feed-through.
        blocks['A'] = _canonical(a_q / den[0], den / den[0])
    sizes = {name: len(parts[1]) for name, parts in blocks.items()}
    offset, position = {}, 4
    for name in blocks:
        offset[name] = position
        position += sizes[name]
    size = position
    unit = np.eye(size + 1)

    def state(name):
        return unit[offset[name]:offset[name] + sizes[name]]

    def output(name, into):
        _, _, c, d = blocks[name]
        return c @ state(name) + d * into

    theta = c_c[0] @ unit[:4]
    tau_k = c_c[1] @ unit[:4]
    error = -theta
    tau_imp = unit[size]
    rows = {}
    if dob:
        u_d = tau_imp - output('PQ', tau_k)
        tau_d = output('A', u_d)
        rows['PQ'] = tau_k
        rows['A'] = u_d
    else:
        tau_d = tau_imp
    e_t = tau_d - tau_k
    current = config.feedforward * tau_d + output('T', e_t)
    rows['I'] = error
    rows['T'] = e_t
    nxt = np.zeros((size, size + 1))
    nxt[:4] = ad @ unit[:4] + np.outer(bd, current)
    for name, (a, b, _, _) in blocks.items():
        nxt[offset[name]:offset[name] + sizes[name]] = a @ state(name) + np.outer(b, rows[name])
    fixed, g = nxt[:, :size], nxt[:, size]
    parts = []
    for b in (b_kpi, b_kdi):
        _, _, c, d = _canonical(b, a_i)
        row = np.zeros(size)
        row[offset['I']:offset['I'] + sizes['I']] = c
        row += d * error[:size]
        parts.append(np.outer(g, row))
    return fixed, parts[0], parts[1]


def discrete_poles(model: GainMapModel, Kpi, Kdi) -> np.ndarray:
    """Poles in z of the loop at the control rate (:func:`~sea_core.model.discrete_loop`).

    Returns
    -------
    ndarray, shape (M, m), complex
        One row per gain set. The loop always has I's filter state (its pole is the Tustin
        image of -wf, inside the unit circle), also for Kpi = Kdi = 0 where discrete_loop
        leaves it out.
    """
    Kpi, Kdi = _gains(Kpi, Kdi)
    out = np.empty((len(Kpi), len(model.discrete_fixed)), dtype=complex)
    for start in range(0, len(Kpi), _CHUNK):
        part = slice(start, start + _CHUNK)
        stack = (model.discrete_fixed + Kpi[part, None, None] * model.discrete_kpi
                 + Kdi[part, None, None] * model.discrete_kdi)
        out[part] = np.linalg.eigvals(stack)
    return out


def discrete_verdicts(model: GainMapModel, Kpi, Kdi,
                      tolerance: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Verdict codes of :func:`~sea_core.model.discrete_stability` and the largest |z|.

    Returns
    -------
    verdict : ndarray of int, shape (M,)
        MARGINAL when the only poles on or outside the unit circle are at z = 1 (a free load).
    radius : ndarray, shape (M,)
        Largest pole magnitude [-].
    """
    poles = discrete_poles(model, Kpi, Kdi)
    magnitude = np.abs(poles)
    at_one = np.abs(poles - 1.0) <= 1e-6
    outside = (magnitude >= 1.0 - tolerance) & ~at_one
    verdict = np.where(outside.any(axis=1), UNSTABLE,
                       np.where(at_one.any(axis=1), MARGINAL, STABLE))
    return verdict, magnitude.max(axis=1)


# -- the map --------------------------------------------------------------------------------------

def gain_map(config: ControllerConfig, Kpi, Kdi, dob: bool,
             band: tuple[float, float] = DEFAULT_BAND,
             points: int = DEFAULT_BAND_POINTS) -> dict[str, np.ndarray]:
    """Every verdict of the map for gain sets (Kpi, Kdi) of one DOB case.

    Parameters
    ----------
    config : ControllerConfig
        Everything but Kpi and Kdi (those of config are ignored) and dob_enabled.
    Kpi, Kdi : array_like, >= 0
        Gains [N*m/rad], [N*m*s/rad], broadcast together and flattened.
    dob : bool
        DOB in the loop.
    band, points
        As :func:`passivity`.

    Returns
    -------
    dict of ndarray, one entry per gain set
        ``Kpi``, ``Kdi``; ``continuous`` and ``discrete`` (verdict codes); ``max_pole_real``
        [1/s]; ``max_pole_radius`` (largest discrete |z|); ``min_re_z`` [N*m*s/rad] and
        ``min_re_z_frequency`` [rad/s]; ``passive``: Re Z >= 0 over the band and the
        continuous loop not unstable (marginal counts: a free load is passive). min Re Z is
        computed for unstable gain sets too, where it means nothing.
    """
    Kpi, Kdi = _gains(Kpi, Kdi)
    model = GainMapModel.build(config, dob)
    poles = continuous_poles(model, Kpi, Kdi)
    continuous = continuous_verdicts(model, Kpi, Kdi)
    discrete, radius = discrete_verdicts(model, Kpi, Kdi)
    min_re_z, frequency = passivity(model, Kpi, Kdi, band, points)
    return {'Kpi': Kpi, 'Kdi': Kdi, 'continuous': continuous, 'discrete': discrete,
            'max_pole_real': poles.real.max(axis=1), 'max_pole_radius': radius,
            'min_re_z': min_re_z, 'min_re_z_frequency': frequency,
            'passive': (continuous != UNSTABLE) & (min_re_z >= 0.0)}
