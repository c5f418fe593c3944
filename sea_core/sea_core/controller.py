"""The impedance controller cascaded with DOB-based torque control (Fig. 4), in discrete time.

One call of :meth:`DobImpedanceController.step` per tick: measurements in (output angle
theta_L [rad], spring torque tau_k [N*m]) and the impedance reference, motor current out [A]:
the impedance law (11), the DOB of Fig. 4 with Pn^-1 of eq. (9) and Q of eq. (10), the torque
PD (8) with feed-forward, and the current limit with back-calculation. Every continuous block
is discretized with Tustin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .filters import DiscreteFilter, FilterCoefficients
from .design import dob_filter, filtered_derivative, pn_inverse
from .params import ControllerConfig, SeaParameterError

__all__ = ['ControllerDesign', 'ControllerOutput', 'DobImpedanceController', 'FILTER_NAMES']


@dataclass(frozen=True)
class ControllerOutput:
    """What one tick computed (every field of the per-tick state message).

    Attributes
    ----------
    current : float
        Current command after the limit [A].
    current_unlimited : float
        Current command before the limit [A].
    saturated : bool
        The limit was active this tick.
    position_error : float
        theta_ref - theta_L [rad].
    impedance_torque : float
        Output of I(s) plus feed-forward torque [N*m].
    disturbance_estimate : float
        DOB estimate d_hat subtracted from the impedance torque [N*m] (0 with the DOB off).
    torque_command : float
        Torque command tau_d after the DOB [N*m] (as realised by the limited current).
    dob_enabled : bool
        DOB switch as of this tick.
    """

    current: float
    current_unlimited: float
    saturated: bool
    position_error: float
    impedance_torque: float
    disturbance_estimate: float
    torque_command: float
    dob_enabled: bool


#: The controller's filters, in the order of :attr:`ControllerDesign.filters`.
FILTER_NAMES = ('d_error', 'd_torque', 'pn_inv_q', 'q', 'fade')


def _derivative_inputs(config: ControllerConfig) -> tuple:
    # What the derivative filters' coefficients depend on.
    return config.control_rate_hz, config.derivative_cutoff_hz


def _observer_inputs(config: ControllerConfig) -> tuple:
    # What the observer's (Pn^-1 Q, Q and its fade copy) depend on: eqs. (9)-(10).
    return config.control_rate_hz, config.Kpt, config.Kdt, config.wq, config.nominal


def _derivative_filters(config: ControllerConfig) -> tuple[FilterCoefficients, ...]:
    d = FilterCoefficients.from_continuous(
        *filtered_derivative(2.0 * math.pi * config.derivative_cutoff_hz), config.period)
    return d, d


def _observer_filters(config: ControllerConfig) -> tuple[FilterCoefficients, ...]:
    num_p, den_p = pn_inverse(config.nominal, config.Kpt, config.Kdt)
    num_q, den_q = dob_filter(config.wq)
    # Pn^-1 Q is proper (relative degree 1) although Pn^-1 alone is not.
    pn_inv_q = FilterCoefficients.from_continuous(np.polymul(num_p, num_q),
                                                  np.polymul(den_p, den_q), config.period)
    q = FilterCoefficients.from_continuous(num_q, den_q, config.period)
    return pn_inv_q, q, q


@dataclass(frozen=True)
class ControllerDesign:
    """One joint's control law for a config: its gains and its five filters' coefficients.

    What :class:`DobImpedanceController` and :class:`~sea_core.controller_bank.ControllerBank`
    both tick with (the single controller's filters and the bank's stacked rows are built from
    it). Build one with :meth:`of`; :meth:`updated` makes the design of a changed config,
    discretizing again only the filters whose continuous blocks the change enters (a new
    Kpi or Kdi, current limit or DOB switch enters none: the filters are kept, the very
    objects).

    Attributes
    ----------
    config : ControllerConfig
        The configuration designed for.
    derivative : tuple of FilterCoefficients
        ``(d_error, d_torque)``: ``s wf/(s + wf)`` at ``derivative_cutoff_hz``.
    observer : tuple of FilterCoefficients
        ``(pn_inv_q, q, fade)``: Pn^-1 Q (eqs. 9-10), Q (eq. 10) and the copy of Q that fades
        the estimate out when the DOB is switched off.
    """

    config: ControllerConfig
    derivative: tuple[FilterCoefficients, ...]
    observer: tuple[FilterCoefficients, ...]

    @classmethod
    def of(cls, config: ControllerConfig) -> 'ControllerDesign':
        """The design of ``config``: every filter Tustin-discretized at its period."""
        return cls(config, _derivative_filters(config), _observer_filters(config))

    def updated(self, config: ControllerConfig) -> 'ControllerDesign':
        """The design of ``config``, sharing the filters it does not change with this one
        (``new.derivative is old.derivative`` when the derivative filters stay)."""
        old = self.config
        derivative = self.derivative if _derivative_inputs(config) == _derivative_inputs(old) \
            else _derivative_filters(config)
        observer = self.observer if _observer_inputs(config) == _observer_inputs(old) \
            else _observer_filters(config)
        return ControllerDesign(config, derivative, observer)

    @property
    def filters(self) -> tuple[FilterCoefficients, ...]:
        """The five filters in the order of :data:`FILTER_NAMES`."""
        return self.derivative + self.observer

    @property
    def slope(self) -> float:
        """d current / d tau_d of a tick [A/(N*m)]: FF + Kpt + Kdt b0 of d_torque (eq. 8)."""
        c = self.config
        return c.feedforward + c.Kpt + c.Kdt * self.derivative[1].b[0]

    @property
    def q_gap(self) -> float:
        """1 - b0 of Q: the divisor of the DOB loop solved for tau_d (Fig. 4)."""
        return 1.0 - self.observer[1].b[0]


class DobImpedanceController:
    """Discrete DOB impedance controller with explicit, inspectable state.

    Parameters
    ----------
    config : ControllerConfig or ControllerDesign
        Gains, cutoffs, limit, rate and nominal plant (a design: with its filters' coefficients
        already discretized).

    Notes
    -----
    Switching the DOB (:meth:`set_dob_enabled`) is bumpless: on enable the observer filters
    are primed at steady state with the present spring torque, so the estimate starts at zero
    and grows in with Q's dynamics; on disable the last estimate is faded to zero through a
    copy of Q (time scale 1/wq), never dropped.
    """

    #: A fading estimate below this magnitude [N*m] is dropped.
    FADE_EPS = 1e-9

    def __init__(self, config: ControllerConfig | ControllerDesign):
        self._set_design(config if isinstance(config, ControllerDesign)
                         else ControllerDesign.of(config))
        (self._d_error, self._d_torque, self._pn_inv_q, self._q,
         self._fade) = (DiscreteFilter.from_coefficients(c) for c in self.design.filters)
        self._dob_on = False
        self._fading = False
        self._last_estimate = 0.0

    def _set_design(self, design: ControllerDesign) -> None:
        self.design = design
        self.config = design.config

    # -- configuration -------------------------------------------------------------------------

    @property
    def dob_enabled(self) -> bool:
        """The DOB switch as last requested: ``config.dob_enabled``."""
        return self.config.dob_enabled

    def set_dob_enabled(self, enabled: bool) -> None:
        """Switch the DOB at the next tick, bumplessly (``config.dob_enabled`` follows)."""
        if bool(enabled) != self.config.dob_enabled:
            self.reconfigure(self.config.replace(dob_enabled=bool(enabled)))

    def reconfigure(self, config: ControllerConfig) -> None:
        """Use ``config`` from the next tick on, keeping the filters' signals continuous.

        Only the filters whose coefficients change (:meth:`ControllerDesign.updated`: a new
        cutoff, torque gain, wq or nominal plant) are rebuilt, and primed at steady state on
        their last input; the DOB's estimate is carried over, so a change of Kpt, Kdt, wq or
        the nominal plant does not step it. A change of Kpi, Kdi or the current limit only
        swaps the gains. ``config.dob_enabled`` switches the DOB at the next tick, bumplessly
        (as :meth:`set_dob_enabled`).

        Raises
        ------
        SeaParameterError
            If ``config`` changes ``control_rate_hz`` (read-only: the filters are built for it).
        """
        old = self.design
        if config.control_rate_hz != old.config.control_rate_hz:
            raise SeaParameterError(
                f'control_rate_hz = {config.control_rate_hz:g} Hz cannot change at runtime '
                f'(running at {old.config.control_rate_hz:g} Hz)')
        new = old.updated(config)
        if new.derivative is not old.derivative:
            for name, coefficients in zip(('_d_error', '_d_torque'), new.derivative):
                rebuilt = DiscreteFilter.from_coefficients(coefficients)
                rebuilt.prime(getattr(self, name).last_input)
                setattr(self, name, rebuilt)
        if new.observer is not old.observer:
            tau_k = self._pn_inv_q.last_input
            estimate = self._last_estimate
            self._pn_inv_q, self._q, self._fade = (DiscreteFilter.from_coefficients(c)
                                                   for c in new.observer)
            # Same trick as at enable: both observer paths at steady state, offset so that
            # d_hat = Pn^-1 Q tau_k - Q tau_d starts from the estimate it had.
            self._pn_inv_q.prime(tau_k)
            self._q.prime(tau_k - estimate)
            if self._fading:
                self._fade.prime(estimate)
        self._set_design(new)

    def reset(self) -> None:
        """Start afresh, as a new controller of this config starts: every filter at zero
        state and zero last input, the observer off (it switches on, primed, at the next tick
        if requested), no fading, a zero estimate; config and DOB switch are kept."""
        for f in (self._d_error, self._d_torque, self._pn_inv_q, self._q, self._fade):
            f.reset()
        self._dob_on = False
        self._fading = False
        self._last_estimate = 0.0

    def prime(self, theta_L: float, tau_k: float, theta_ref: float = 0.0,
              tau_ff: float = 0.0) -> None:
        """Set the derivative filters at rest on these signals, so the first tick has no kick.

        A new controller starts from zero filter states, the model's "at rest" (a reference
        step at the first tick then gets the derivative kick of I(s), as in eq. (15)). A node
        that takes over a live actuator primes instead.
        """
        error = theta_ref - theta_L
        self._d_error.prime(error)
        self._d_torque.prime(self.config.Kpi * error + tau_ff - tau_k)

    # -- the tick ---------------------------------------------------------------------------------

    def _apply_switch(self, tau_k: float) -> None:
        requested = self.config.dob_enabled
        if requested and not self._dob_on:
            # Zero estimate primed with the present signal: both observer paths at steady
            # state for tau_k, so d_hat = Pn^-1 Q tau_k - Q tau_k = 0 (Pn^-1(0) = Q(0) = 1).
            self._pn_inv_q.prime(tau_k)
            self._q.prime(tau_k)
            if self._fading:
                # Re-enabled while fading: hand the remaining estimate back to Q's path.
                self._q.prime(tau_k - self._fade.output(0.0))
                self._fading = False
            self._dob_on = True
        elif not requested and self._dob_on:
            self._fade.prime(self._last_estimate)
            self._fading = True
            self._dob_on = False

    def step(self, theta_L: float, tau_k: float, theta_ref: float = 0.0, *,
             tau_ff: float = 0.0) -> ControllerOutput:
        """Compute one tick.

        Per tick, with the paper's symbols:

        - impedance (11): ``tau_imp = Kpi e + Kdi de/dt (+ tau_ff)``, ``e = theta_ref - theta_L``;
        - DOB (Fig. 4): ``d_hat = Pn^-1 Q tau_k - Q tau_d`` and ``tau_d = tau_imp - d_hat``,
          with Pn^-1 of eq. (9) and Q of eq. (10); this loop through Q's feed-through is
          solved exactly;
        - torque PD (8) plus feed-forward:
          ``i = FF tau_d + Kpt (tau_d - tau_k) + Kdt d(tau_d - tau_k)/dt``;
        - current limit; while saturated, tau_d is recomputed from the limited current
          (back-calculation) before it enters Q and the derivative filter, so neither winds
          up.

        Derivative terms use a first-order filter, ``s wf/(s + wf)`` at
        ``derivative_cutoff_hz`` (250 Hz in the paper, Section II-B), discretized with Tustin.

        Parameters
        ----------
        theta_L : float
            Measured output angle [rad].
        tau_k : float
            Measured spring torque [N*m].
        theta_ref : float
            Reference output angle [rad].
        tau_ff : float, keyword-only
            Feed-forward torque added to the impedance torque [N*m].

        The reference velocity enters no term: the derivative acts on the error, as I(s) does
        in eq. (15), so a reference given as samples of a smooth trajectory gets its velocity
        from them (keyword-only ``tau_ff`` makes a call that still passes one fail).

        Returns
        -------
        ControllerOutput
        """
        cfg = self.config
        error = theta_ref - theta_L
        self._apply_switch(tau_k)

        # Impedance PD, eq. (11), derivative filtered.
        tau_imp = cfg.Kpi * error + cfg.Kdi * self._d_error.advance(error) + tau_ff

        # DOB, Fig. 4: tau_d = tau_imp - (Pn^-1 Q tau_k - Q tau_d), solved for tau_d.
        if self._dob_on:
            pq = self._pn_inv_q.output(tau_k)
            q_b0 = self._q.feedthrough
            tau_d = (tau_imp - pq + self._q.free_output) / (1.0 - q_b0)
        elif self._fading:
            tau_d = tau_imp - self._fade.output(0.0)
        else:
            tau_d = tau_imp

        # Torque PD, eq. (8), plus feed-forward FF = 1/(N kt).
        ff = cfg.feedforward
        d_b0 = self._d_torque.feedthrough
        d_free = self._d_torque.free_output
        slope = ff + cfg.Kpt + cfg.Kdt * d_b0        # d current / d tau_d this tick
        current_unlimited = (ff * tau_d + cfg.Kpt * (tau_d - tau_k)
                             + cfg.Kdt * (d_b0 * (tau_d - tau_k) + d_free))
        limit = cfg.current_limit
        current = min(max(current_unlimited, -limit), limit)
        saturated = current != current_unlimited
        if saturated:
            # Back-calculation: the torque command the limited current realises.
            tau_d = tau_d + (current - current_unlimited) / slope

        self._d_torque.advance(tau_d - tau_k)
        if self._dob_on:
            estimate = self._pn_inv_q.advance(tau_k) - self._q.advance(tau_d)
        elif self._fading:
            estimate = self._fade.advance(0.0)
            if abs(estimate) < self.FADE_EPS and abs(self._fade.output(0.0)) < self.FADE_EPS:
                self._fading = False
        else:
            estimate = 0.0
        self._last_estimate = estimate
        return ControllerOutput(current, current_unlimited, saturated, error,
                                tau_imp, estimate, tau_d, cfg.dob_enabled)
