"""Closed-loop model of the DOB impedance-controlled SEA: eqs. (4)-(15) of the paper.

The closed-loop responses (14) and (15) are built as exact polynomial ratios: every block is a
ratio of polynomials in s, and numerator and denominator of (14)/(15) are multiplied through
by a least common denominator that is written out factor by factor. Multiplying rational
blocks as transfer functions and cancelling afterwards (minreal) leaves near-cancelling
pole/zero pairs that can be mistaken for unstable poles; clearing the known factors avoids
that. The result is a :class:`control.TransferFunction`, and python-control does the rest
(step responses, step metrics, frequency responses, poles).

Polynomials are numpy coefficient arrays, highest power of s first.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from functools import reduce
from typing import Mapping, Sequence

import control
import numpy as np

# The controller's blocks live in design (no python-control there: the loop imports them).
from .design import dob_filter, filtered_derivative, pn_inverse
from .params import ControllerConfig, PlantParameters

__all__ = [
    'filtered_derivative', 'pn_inverse', 'dob_filter', 'plant_transfer_functions',
    'ClosedLoopModel', 'StepMetrics', 'step_metrics', 'desired_reference_response',
    'desired_external_torque_response', 'frequency_response', 'torque_loop_damping',
    'kdt_for_damping', 'discrete_loop', 'discrete_stability', 'scaled_roots',
]

Poly = np.ndarray


def _poly(*coefficients: float) -> Poly:
    return np.atleast_1d(np.asarray(coefficients, dtype=float))


def _mul(*polys: Sequence[float]) -> Poly:
    return reduce(np.polymul, polys, _poly(1.0))


def plant_transfer_functions(p: PlantParameters) -> dict[str, tuple[Poly, Poly]]:
    """Open-loop transfer functions U, V, W, X of eqs. (4)-(7), sharing D(s).

    Returns
    -------
    dict
        ``{'U': (num, D), 'V': ..., 'W': ..., 'X': ...}``: theta_L/i_m [rad/A],
        theta_L/tau_ext [rad/(N*m)], tau_k/i_m [N*m/A], tau_k/tau_ext [-].
    """
    n2 = p.N ** 2
    d = _poly(n2 * p.Jm * p.JL,
              n2 * p.Jm * p.bL + n2 * p.bm * p.JL,
              p.k * p.JL + n2 * p.bm * p.bL + n2 * p.Jm * p.k,
              p.k * p.bL + n2 * p.bm * p.k,
              0.0)
    return {
        'U': (_poly(p.N * p.kt * p.k), d),
        'V': (_poly(n2 * p.Jm, n2 * p.bm, p.k), d),
        'W': (_poly(p.N * p.JL * p.kt * p.k, p.N * p.bL * p.kt * p.k, 0.0), d),
        'X': (_poly(-n2 * p.Jm * p.k, -n2 * p.bm * p.k, 0.0), d),
    }


def desired_external_torque_response(JL: float, Kpi: float, Kdi: float) -> control.TransferFunction:
    """Desired theta_L/tau_ext, eq. (12) [rad/(N*m)]."""
    return control.tf([1.0], [JL, Kdi, Kpi])


def desired_reference_response(JL: float, Kpi: float, Kdi: float) -> control.TransferFunction:
    """Desired theta_L/theta_ref, eq. (13) [-]."""
    return control.tf([Kdi, Kpi], [JL, Kdi, Kpi])


def _cleared(terms: Sequence[tuple[Poly, Sequence[str]]], lcd: Sequence[str],
             factors: Mapping[str, Poly]) -> Poly:
    """Sum of ``num / prod(den factors)`` multiplied by ``prod(lcd factors)``, exactly.

    Each term names the factors of its denominator; the LCD must contain them (as a multiset),
    and the term is multiplied by the factors left over instead of dividing polynomials.
    """
    total = _poly(0.0)
    for num, den in terms:
        rest = Counter(lcd)
        rest.subtract(Counter(den))
        if any(count < 0 for count in rest.values()):
            raise ValueError(f'denominator {den} is not part of the LCD {lcd}')
        multiplier = _mul(*[factors[name] for name, count in rest.items()
                            for _ in range(count)])
        total = np.polyadd(total, np.polymul(num, multiplier))
    return np.trim_zeros(total, 'f') if np.any(total) else _poly(0.0)


@dataclass(frozen=True)
class StepMetrics:
    """Step-response metrics (python-control's ``step_info`` convention).

    Attributes
    ----------
    rise_time : float
        10 % to 90 % of the steady-state value [s].
    settling_time : float
        Last entry into the 2 % band around the steady-state value [s].
    overshoot : float
        Peak above the steady-state value [% of it].
    steady_state : float
        Final value, in the output's unit per unit of step amplitude times the amplitude.
    peak : float
        Largest output magnitude.
    """

    rise_time: float
    settling_time: float
    overshoot: float
    steady_state: float
    peak: float


def step_metrics(system, amplitude: float = 1.0, timepts=None) -> StepMetrics:
    """Metrics of the response of ``system`` to a step of ``amplitude``.

    Parameters
    ----------
    system : control.LTI
        Stable SISO system.
    amplitude : float
        Step size in the input's unit; the outputs scale with it.
    timepts : array_like, optional
        Time points [s]; python-control picks them from the poles when omitted.
    """
    info = control.step_info(system, timepts=timepts)
    return StepMetrics(rise_time=float(info['RiseTime']),
                       settling_time=float(info['SettlingTime']),
                       overshoot=float(info['Overshoot']),
                       steady_state=float(info['SteadyStateValue']) * amplitude,
                       peak=float(info['Peak']) * abs(amplitude))


def scaled_roots(poly: Sequence[float]) -> np.ndarray:
    """Roots of ``poly`` (highest power first), found on a balanced frequency scale.

    The coefficients of (14)-(15) span dozens of decades (``N^2 Jm JL`` against
    ``k Kpi ...``). Substituting ``s = w0 x`` with ``w0 = |a_last / a_0|^(1/n)`` makes the
    first and last coefficients equal in magnitude before the companion-matrix eigenvalues are
    taken, then scales the roots back. Exact zeros at the end are roots at the origin.

    Raises
    ------
    ValueError
        If a coefficient is not finite.
    """
    coefficients = np.trim_zeros(np.asarray(poly, dtype=float), 'f')
    if not np.all(np.isfinite(coefficients)):
        raise ValueError('polynomial coefficients are not finite')
    origin = len(coefficients) - len(np.trim_zeros(coefficients, 'b'))
    core = np.trim_zeros(coefficients, 'b')
    degree = len(core) - 1
    if degree < 1:
        return np.zeros(origin, dtype=complex)
    w0 = (abs(core[-1]) / abs(core[0])) ** (1.0 / degree)
    scaled = core * w0 ** np.arange(degree, -1, -1, dtype=float)
    scaled = scaled / np.max(np.abs(scaled))
    roots = np.roots(scaled).astype(complex) * w0
    return np.concatenate([roots, np.zeros(origin, dtype=complex)])


class ClosedLoopModel:
    """Closed-loop responses (14) and (15) of Fig. 4 for one parameter set.

    Parameters
    ----------
    plant : PlantParameters
        The actual plant, in U, V, W, X (eqs. 4-7).
    config : ControllerConfig
        Gains, wq and the nominal plant used in Pn^-1 (eq. 9) and FF.
    dob : bool, optional
        DOB in the loop; ``False`` sets Q = 0. Defaults to ``config.dob_enabled``.
    derivative_filters : bool
        Give the derivative terms of I(s) and T(s) the controller's first-order filters at
        ``config.derivative_cutoff_hz``; the paper's equations omit them (False).
    """

    def __init__(self, plant: PlantParameters, config: ControllerConfig,
                 dob: bool | None = None, derivative_filters: bool = False):
        self.plant = plant
        self.config = config
        self.dob = config.dob_enabled if dob is None else bool(dob)
        self.derivative_filters = bool(derivative_filters)
        self._build()

    def _build(self) -> None:
        cfg = self.config
        wf = 2.0 * math.pi * cfg.derivative_cutoff_hz if self.derivative_filters else None
        n_der, d_der = filtered_derivative(wf)
        blocks = plant_transfer_functions(self.plant)
        n_u, d = blocks['U']
        n_v = blocks['V'][0]
        n_w = blocks['W'][0]
        # I = Kpi + Kdi D(s), T = Kpt + Kdt D(s), over the common filter denominator.
        n_i = np.polyadd(cfg.Kpi * d_der, cfg.Kdi * n_der)
        n_t = np.polyadd(cfg.Kpt * d_der, cfg.Kdt * n_der)
        d_f = d_der
        g = np.polyadd(cfg.feedforward * d_f, n_t)           # beta = FF + T = g / d_f
        factors = {'D': d, 'dI': d_f, 'dT': d_f}
        if self.dob:
            n_p, d_p = pn_inverse(cfg.nominal, cfg.Kpt, cfg.Kdt)
            n_q, d_q = dob_filter(cfg.wq)
            factors['dQ'] = d_q
            if wf is None:
                # Unfiltered T: d_p = N kt k (FF + T) exactly (eq. 9), so Pn^-1 Q beta
                # = n_p n_q / (N kt k d_q); cancelling here keeps a spurious pole out.
                nkk = cfg.nominal.N * cfg.nominal.kt * cfg.nominal.k
                pqb = (_mul(n_p, n_q) / nkk, ['dQ'])
            else:
                factors['dP'] = d_p
                pqb = (_mul(n_p, n_q, g), ['dP', 'dQ', 'dT'])
            alpha = (np.polysub(d_q, np.pad(n_q, (len(d_q) - len(n_q), 0))), ['dQ'])
        else:
            pqb = (_poly(0.0), [])
            alpha = (_poly(1.0), [])
        lcd = ['D', 'dI', 'dT'] + (['dQ'] if self.dob else []) + \
            (['dP'] if self.dob and wf is not None else [])

        def times(*parts):
            num = _mul(*[part[0] for part in parts])
            den = [name for part in parts for name in part[1]]
            return num, den

        u_ = (n_u, ['D'])
        v_ = (n_v, ['D'])
        w_ = (n_w, ['D'])
        i_ = (n_i, ['dI'])
        t_ = (n_t, ['dT'])
        beta = (g, ['dT'])
        one = (_poly(1.0), [])
        # Denominator shared by (14) and (15): (Pn^-1 Q W + U I) beta + (T W + 1) alpha.
        den = _cleared([times(pqb, w_), times(u_, i_, beta), times(t_, w_, alpha),
                        times(one, alpha)], lcd, factors)
        # (15): U I beta.
        num_ref = _cleared([times(u_, i_, beta)], lcd, factors)
        # (14): (VW - UX)[Pn^-1 Q beta + T alpha] + V alpha, with VW - UX = U exactly.
        num_ext = _cleared([times(u_, pqb), times(u_, t_, alpha), times(v_, alpha)],
                           lcd, factors)
        self._den = den
        self._num_ref = num_ref
        self._num_ext = num_ext
        # The gains enter the denominator only through U I beta, I = Kpi + Kdi D(s): kept
        # for denominator_terms(), which splits it into its parts in Kpi and Kdi.
        self._den_parts = (lcd, factors, [times(pqb, w_), times(t_, w_, alpha),
                                          times(one, alpha)],
                           [times(u_, (d_der, ['dI']), beta), times(u_, (n_der, ['dI']), beta)])

    def reference_response(self) -> control.TransferFunction:
        """theta_L / theta_ref, eq. (15) [-]."""
        return control.tf(self._num_ref, self._den)

    def external_torque_response(self) -> control.TransferFunction:
        """theta_L / tau_ext, eq. (14) [rad/(N*m)]."""
        return control.tf(self._num_ext, self._den)

    def desired_reference_response(self) -> control.TransferFunction:
        """Desired theta_L / theta_ref, eq. (13), with this model's J_L, Kpi, Kdi."""
        return desired_reference_response(self.plant.JL, self.config.Kpi, self.config.Kdi)

    def desired_external_torque_response(self) -> control.TransferFunction:
        """Desired theta_L / tau_ext, eq. (12), with this model's J_L, Kpi, Kdi."""
        return desired_external_torque_response(self.plant.JL, self.config.Kpi, self.config.Kdi)

    def denominator_terms(self) -> tuple[Poly, Poly, Poly]:
        """The shared denominator of (14)-(15) as ``fixed + Kpi * kpi + Kdi * kdi``.

        The denominator is affine in the impedance gains (they enter through U I beta
        only), and the numerator of (14) does not depend on them: a map over (Kpi, Kdi)
        needs these three polynomials once.

        Returns
        -------
        fixed, kpi, kdi : ndarray
            Coefficients, highest power of s first, padded to one length; this model's own
            Kpi and Kdi play no part.
        """
        lcd, factors, fixed, gains = self._den_parts
        polys = [_cleared(fixed, lcd, factors)] + [_cleared([term], lcd, factors)
                                                   for term in gains]
        size = max(len(p) for p in polys)
        return tuple(np.pad(p, (size - len(p), 0)) for p in polys)

    def poles(self) -> np.ndarray:
        """Closed-loop poles [rad/s], the roots of the shared denominator of (14)-(15)."""
        return scaled_roots(self._den)

    def stability(self, tolerance: float = 1e-6) -> tuple[str, complex | None]:
        """Classify the closed loop.

        Returns
        -------
        verdict : {'stable', 'marginal', 'unstable'}
            'marginal' when the only poles not in the open left half-plane sit at the origin
            (nothing holds the load, e.g. Kpi = Kdi = 0 in the transparency test).
        pole : complex or None
            The offending pole (largest real part) for 'unstable'/'marginal'.
        """
        poles = self.poles()
        scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
        origin = np.abs(poles) <= tolerance * scale
        rhp = (poles.real >= -tolerance * scale) & ~origin
        if np.any(rhp):
            return 'unstable', complex(poles[rhp][np.argmax(poles[rhp].real)])
        if np.any(origin):
            return 'marginal', complex(poles[origin][0])
        return 'stable', None

    def is_stable(self) -> bool:
        """True when every closed-loop pole lies in the open left half-plane."""
        return self.stability()[0] == 'stable'


def frequency_response(system, omega) -> np.ndarray:
    """Complex response of ``system`` at angular frequencies ``omega`` [rad/s]."""
    return np.asarray(system(1j * np.asarray(omega, dtype=float)), dtype=complex)


def torque_loop_damping(nominal: PlantParameters, Kpt: float, Kdt: float) -> float:
    """Damping ratio of the fixed-output torque loop, the denominator of Pn (eq. 9) [-].

    Pn^-1's numerator ``N^2 Jm s^2 + (N^2 bm + N kt k Kdt) s + (k + N kt k Kpt)`` is the
    characteristic polynomial of that loop.
    """
    a2, a1, a0 = pn_inverse(nominal, Kpt, Kdt)[0]
    return float(a1 / (2.0 * math.sqrt(a2 * a0)))


def kdt_for_damping(nominal: PlantParameters, Kpt: float, zeta: float) -> float:
    """Kdt [A*s/(N*m)] that gives the fixed-output torque loop the damping ratio ``zeta``.

    Used for the paper's Fig. 5 case "Kpt = 5 with Kdt raised to keep the damping".
    """
    p = nominal
    nkk = p.N * p.kt * p.k
    a2 = p.N ** 2 * p.Jm
    a0 = p.k + nkk * Kpt
    return float((2.0 * zeta * math.sqrt(a2 * a0) - p.N ** 2 * p.bm) / nkk)


def discrete_loop(plant: PlantParameters, config: ControllerConfig,
                  dob: bool | None = None) -> control.StateSpace:
    """The loop as the controller runs it: discrete time at ``config.control_rate_hz``.

    The plant of eqs. (1)-(2) is sampled with a zero-order hold (the current is held over a
    period), the controller's blocks are Tustin-discretized exactly as
    :class:`sea_core.controller.DobImpedanceController` builds them, and the current limit is
    left out. Its poles show what the continuous model (14)-(15) cannot: the effect of the
    sampling rate on stability.

    Returns
    -------
    control.StateSpace
        Discrete system (``dt`` = period), inputs ``theta_ref`` [rad] and ``tau_ext`` [N*m],
        output ``theta_L`` [rad].
    """
    from .filters import tustin
    from .plant import state_space

    dob = config.dob_enabled if dob is None else bool(dob)
    dt = config.period
    a, b, c = state_space(plant)
    sea = control.c2d(control.ss(a, b[:, :2], c, 0), dt, 'zoh')
    sea = control.ss(sea, inputs=['i', 'tau_ext'], outputs=['theta_L', 'tau_k'], name='sea')
    wf = 2.0 * math.pi * config.derivative_cutoff_hz

    def block(num, den, inputs, outputs, name):
        if not np.any(num):     # e.g. Kpi = Kdi = 0: a zero gain, not a degenerate fraction
            return control.ss([], [], [], [[0.0]], dt, inputs=inputs, outputs=outputs,
                              name=name)
        return control.ss(control.tf(*tustin(num, den, dt), dt), inputs=inputs,
                          outputs=outputs, name=name)

    n_d, d_d = filtered_derivative(wf)
    parts = [
        sea,
        block(np.polyadd(config.Kpi * d_d, config.Kdi * n_d), d_d, 'e', 'tau_imp', 'I'),
        block(np.polyadd(config.Kpt * d_d, config.Kdt * n_d), d_d, 'e_t', 'i_fb', 'T'),
        control.ss([], [], [], [[config.feedforward]], dt, inputs='tau_d', outputs='i_ff',
                   name='FF'),
        control.summing_junction(['theta_ref', '-theta_L'], 'e', name='s_e', dt=dt),
        control.summing_junction(['tau_d', '-tau_k'], 'e_t', name='s_t', dt=dt),
        control.summing_junction(['i_fb', 'i_ff'], 'i', name='s_i', dt=dt),
    ]
    if dob:
        n_p, d_p = pn_inverse(config.nominal, config.Kpt, config.Kdt)
        n_q, d_q = dob_filter(config.wq)
        b_q, a_q = tustin(n_q, d_q, dt)
        parts += [
            block(np.polymul(n_p, n_q), np.polymul(d_p, d_q), 'tau_k', 'pq', 'PQ'),
            control.summing_junction(['tau_imp', '-pq'], 'u_d', name='s_u', dt=dt),
            # tau_d = tau_imp - (Pn^-1 Q tau_k - Q tau_d) solved for tau_d, as the controller
            # does each tick: tau_d = (tau_imp - Pn^-1 Q tau_k) / (1 - Q).
            control.ss(control.tf(a_q, a_q - b_q, dt), inputs='u_d', outputs='tau_d',
                       name='inv_alpha'),
        ]
    else:
        parts.append(control.summing_junction(['tau_imp'], 'tau_d', name='s_d', dt=dt))
    return control.interconnect(parts, inputs=['theta_ref', 'tau_ext'], outputs=['theta_L'])


def discrete_stability(plant: PlantParameters, config: ControllerConfig,
                       dob: bool | None = None,
                       tolerance: float = 1e-9) -> tuple[str, complex | None]:
    """Classify :func:`discrete_loop`: 'stable', 'marginal' (poles on z = 1 only: a free
    load) or 'unstable', with the offending pole in z (None when stable)."""
    poles = discrete_loop(plant, config, dob).poles()
    if not np.all(np.isfinite(poles)):
        raise FloatingPointError('the discrete loop has non-finite poles')
    magnitude = np.abs(poles)
    at_one = np.abs(poles - 1.0) <= 1e-6
    outside = (magnitude >= 1.0 - tolerance) & ~at_one
    if np.any(outside):
        return 'unstable', complex(poles[outside][np.argmax(magnitude[outside])])
    if np.any(at_one):
        return 'marginal', complex(poles[at_one][0])
    return 'stable', None
