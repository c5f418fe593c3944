"""N DOB impedance controllers (Fig. 4) ticked together, vectorized over the joints.

:class:`ControllerBank` computes per joint exactly what :class:`~sea_core.controller.
DobImpedanceController` computes (same filters, same operations in the same order), one tick
of all N joints per :meth:`~ControllerBank.step` on arrays of length N, with no Python loop
over the joints. Each joint keeps its own :class:`~sea_core.params.ControllerConfig` (gains,
cutoffs, wq, nominal plant, current limit, DOB switch); the control rate is common.

The five filters of every joint are stacked: coefficients ``b``, ``a`` of shape
``(5, N, ORDER + 1)``, transposed direct form II state of shape ``(5, N, ORDER)``, filters of
a lower order padded with zeros (Pn^-1 Q is of order 2 instead of 3 when Kdt = 0). The tick
costs some 30 numpy calls whatever N is, so it pays from a few joints on.
"""

from __future__ import annotations

import operator
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from .controller import FILTER_NAMES, ControllerDesign, ControllerOutput, DobImpedanceController
from .filters import FilterCoefficients
from .params import ControllerConfig, SeaParameterError

__all__ = ['BankOutput', 'ControllerBank', 'ORDER', 'BANK_FILTERS']

#: Order every filter is padded to: Pn^-1 Q of eqs. (9)-(10), the highest, is of order 3.
ORDER = 3
#: The filters in the bank's order (rows of ``b``, ``a``, ``state``): those whose input is
#: known at the start of a tick first, then those fed the torque command, then the fade copy.
BANK_FILTERS = ('d_error', 'pn_inv_q', 'd_torque', 'q', 'fade')
D_ERROR, PN_INV_Q, D_TORQUE, Q, FADE = range(len(BANK_FILTERS))
#: Row in the bank of each filter of ControllerDesign.filters.
_ROW = tuple(BANK_FILTERS.index(name) for name in FILTER_NAMES)
# Per-joint constants of the tick, as arrays of shape (N,).
_CONSTANTS = ('Kpi', 'Kdi', 'Kpt', 'Kdt', 'ff', 'limit', 'neg_limit', 'slope', 'q_gap')


class BankOutput(NamedTuple):
    """What one tick of the bank computed: the fields of ControllerOutput, one entry per joint.

    A named tuple rather than a frozen dataclass: it is made every tick, and a frozen
    dataclass's ``__init__`` alone costs some 2 us.

    Attributes
    ----------
    current, current_unlimited : ndarray, shape (N,)
        Current command after and before the limit [A].
    saturated : ndarray of bool, shape (N,)
        The limit was active this tick.
    position_error : ndarray, shape (N,)
        theta_ref - theta_L [rad].
    impedance_torque : ndarray, shape (N,)
        Output of I(s) plus feed-forward torque [N*m].
    disturbance_estimate : ndarray, shape (N,)
        DOB estimate d_hat [N*m] (0 with the DOB off).
    torque_command : ndarray, shape (N,)
        Torque command tau_d after the DOB, as realised by the limited current [N*m].
    dob_enabled : ndarray of bool, shape (N,)
        DOB switch as of this tick.
    """

    current: np.ndarray
    current_unlimited: np.ndarray
    saturated: np.ndarray
    position_error: np.ndarray
    impedance_torque: np.ndarray
    disturbance_estimate: np.ndarray
    torque_command: np.ndarray
    dob_enabled: np.ndarray

    def joint(self, index: int) -> ControllerOutput:
        """The output of joint ``index`` as the single-joint controller returns it."""
        return ControllerOutput(
            float(self.current[index]), float(self.current_unlimited[index]),
            bool(self.saturated[index]), float(self.position_error[index]),
            float(self.impedance_torque[index]), float(self.disturbance_estimate[index]),
            float(self.torque_command[index]), bool(self.dob_enabled[index]))


def _one_line(array: np.ndarray) -> str:
    # The values on one line (flattened: the message gives the shape), long ones elided.
    if array.ndim == 0:
        return f'{array.item():.6g}'
    values = [f'{v:.6g}' for v in np.ravel(array).tolist()]
    if len(values) > 8:
        values = values[:3] + ['...'] + values[-3:]
    return '[' + ', '.join(values) + ']'


def _first(value) -> float:
    # The one joint's value of a float or an array of one (or of shape ()).
    return value if type(value) is float else float(np.ravel(value)[0])


class ControllerBank:
    """N discrete DOB impedance controllers with explicit, stacked state.

    Parameters
    ----------
    configs : sequence of ControllerConfig, length N >= 1
        One per joint, all with the same ``control_rate_hz``.
    vectorized : bool, optional
        False ticks the one joint as its DobImpedanceController (N = 1 only: :attr:`single`);
        True runs numpy's arrays whatever N (the tests' way to check them at N = 1). Default:
        False for one joint, True for several (one joint on arrays of one: a median 10.7 us a
        tick in-process, against 4.5 us through its single controller).

    Raises
    ------
    SeaParameterError
        If ``configs`` is empty, holds something else than ControllerConfig, or the rates
        differ (the message names the joints and both rates).
    ValueError
        If ``vectorized`` is False for several joints.

    Attributes
    ----------
    b, a : ndarray, shape (5, N, ORDER + 1)
        Discrete coefficients of the filters (read-only views), rows in the order of
        :data:`BANK_FILTERS` (0: d_error, 1: pn_inv_q, 2: d_torque, 3: q, 4: fade).
    state : ndarray, shape (5, N, ORDER)
        Their transposed direct form II state (scipy's ``lfilter`` convention; read-only).
        Every filter advances every tick; the state of one the single controller holds still
        (Pn^-1 Q and Q with the observer off, the fade copy when not fading) is dead until
        it is primed again, so it may differ from the single controller's.
    last_input : ndarray, shape (5, N)
        The input each filter last committed (dead ones as ``state``).
    dob_on, fading : ndarray of bool, shape (N,)
        Observer active; estimate fading out after a switch-off.
    last_estimate : ndarray, shape (N,)
        The DOB estimate of the last tick [N*m].

    Notes
    -----
    The semantics per joint are those of DobImpedanceController: a bumpless DOB switch
    (primed at steady state on enable, faded through a copy of Q on disable), reconfigure
    priming the rebuilt filters on their last input and carrying the estimate over, prime for
    a take-over without a derivative kick. Reading the attributes is fine; change them only
    through the methods. With :attr:`single` set (one joint, by default) the single
    controller holds the state and ticks, and the arrays above stay at rest. Inputs are not checked for finiteness (as in the single controller,
    the node does that).
    """

    FADE_EPS = DobImpedanceController.FADE_EPS

    def __init__(self, configs: Sequence[ControllerConfig], vectorized: bool | None = None):
        configs = tuple(configs)
        self._check_configs(configs)
        n = len(configs)
        if vectorized is False and n != 1:
            raise ValueError(f'vectorized = False ticks one DobImpedanceController: it needs '
                             f'one joint, not {n}')
        # One joint (by default): its own controller ticks, on floats; the arrays stay at rest.
        self._single = DobImpedanceController(configs[0]) \
            if (vectorized is None and n == 1) or vectorized is False else None
        self._designs = [ControllerDesign.of(config) for config in configs] \
            if self._single is None else [self._single.design]
        self._configs = configs
        self._shape = (n,)
        rows = len(BANK_FILTERS)
        # Stored coefficient-major, (ORDER [+ 1], 5, N): the tick's arithmetic then runs on
        # contiguous (5, N) planes; b, a and state show them as (5, N, ORDER [+ 1]). The state
        # has one more plane, always 0, so that every plane updates as s[i] <- b[i+1] u +
        # s[i+1] - a[i+1] y, the last one too.
        self._b = np.zeros((ORDER + 1, rows, n))
        self._a = np.zeros((ORDER + 1, rows, n))
        self._zi_unit = np.zeros((ORDER, rows, n))
        self._state_ext = np.zeros((ORDER + 1, rows, n))
        self._state = self._state_ext[:ORDER]
        self.last_input = np.zeros((rows, n))
        self.dob_on = np.zeros(n, dtype=bool)
        self.fading = np.zeros(n, dtype=bool)
        self._dob_requested = np.array([c.dob_enabled for c in configs], dtype=bool)
        self._dob_snapshot = self._frozen(self._dob_requested)
        self._switch_pending = bool(self._dob_requested.any())
        self.last_estimate = np.zeros(n)
        # Kpt and FF per joint stacked as the rows of the torque error and tau_d (D_TORQUE,
        # Q), for one product in step(); the gains Kpt and ff are views of its rows.
        self._pd_gains = np.zeros((2, n))
        self._gains = {name: np.zeros(n) for name in _CONSTANTS}
        self._gains['Kpt'], self._gains['ff'] = self._pd_gains
        self._constants = tuple(self._gains[name] for name in _CONSTANTS)
        # Views that step() reads; the arrays behind them are only ever written in place.
        self._free = tuple(self._state[0])
        self._b0_start, self._free_start = self._b[0, :D_TORQUE], self._state[0, :D_TORQUE]
        self._b0_end, self._free_end = self._b[0, D_TORQUE:FADE], self._state[0, D_TORQUE:FADE]
        # The tails of b and -a stacked, (2, ORDER, 5, N), so that one product with the
        # tick's inputs and outputs stacked, (2, 1, 5, N), gives both terms of the state update.
        self._ba_tail = np.zeros((2, ORDER, rows, n))
        self._s_next = self._state_ext[1:]
        # The tick's input and output of each filter (rows of BANK_FILTERS), stacked for the
        # state update, and the views step() fills; the fade copy's input stays 0. A tick
        # returns copies, never these.
        self._io = np.zeros((2, 1, rows, n))
        inputs, outputs = self._io[0, 0], self._io[1, 0]
        self._rows = (inputs, outputs, inputs[:D_TORQUE], outputs[:D_TORQUE],
                      inputs[D_TORQUE:FADE], outputs[D_TORQUE:FADE]) + tuple(inputs[:FADE]) \
            + tuple(outputs)
        for j, design in enumerate(self._designs):
            for k, new in zip(_ROW, design.filters):
                self._set_filter(k, j, new)
            self._set_gains(j, design)
        self._update_modes()

    # -- configuration -------------------------------------------------------------------------

    @staticmethod
    def _check_configs(configs: tuple) -> None:
        if not configs:
            raise SeaParameterError('a controller bank needs at least one joint (configs is '
                                    'empty)')
        for j, config in enumerate(configs):
            if not isinstance(config, ControllerConfig):
                raise SeaParameterError(f'joint {j}: config = {config!r} must be a '
                                        'ControllerConfig')
        rate = configs[0].control_rate_hz
        for j, config in enumerate(configs):
            if config.control_rate_hz != rate:
                raise SeaParameterError(
                    f'joint {j}: control_rate_hz = {config.control_rate_hz:g} Hz differs '
                    f'from joint 0\'s {rate:g} Hz; the bank ticks all joints at one rate')

    def __len__(self) -> int:
        return self._shape[0]

    @property
    def single(self) -> DobImpedanceController | None:
        """The one joint's controller when it ticks alone (see ``vectorized``), else None."""
        return self._single

    @property
    def configs(self) -> tuple[ControllerConfig, ...]:
        """The configuration of each joint."""
        return self._configs

    @property
    def designs(self) -> tuple[ControllerDesign, ...]:
        """The design (gains and filter coefficients) each joint ticks with."""
        return tuple(self._designs)

    @property
    def control_rate_hz(self) -> float:
        """The common tick rate [Hz]."""
        return self._configs[0].control_rate_hz

    @property
    def period(self) -> float:
        """Tick period [s]."""
        return self._configs[0].period

    @property
    def dob_enabled(self) -> np.ndarray:
        """The DOB switch of each joint as last requested (a copy), shape (N,)."""
        return self._dob_requested.copy()

    def _index(self, index) -> int:
        try:
            j = operator.index(index)
        except TypeError:
            raise SeaParameterError(f'joint index {index!r} must be an integer') from None
        if not 0 <= j < len(self):
            raise SeaParameterError(f'joint index {j} is out of range for {len(self)} joints '
                                    f'(0 to {len(self) - 1})')
        return j

    @property
    def b(self) -> np.ndarray:
        """Numerator coefficients in z^-1, shape (5, N, ORDER + 1) (a read-only view)."""
        return self._view(self._b)

    @property
    def a(self) -> np.ndarray:
        """Denominator coefficients in z^-1, ``a[..., 0] == 1``, shape (5, N, ORDER + 1)."""
        return self._view(self._a)

    @property
    def state(self) -> np.ndarray:
        """Transposed direct form II state, shape (5, N, ORDER) (a read-only view)."""
        return self._view(self._state)

    @staticmethod
    def _view(array: np.ndarray) -> np.ndarray:
        view = array.transpose(1, 2, 0)
        view.flags.writeable = False
        return view

    @staticmethod
    def _frozen(array: np.ndarray) -> np.ndarray:
        copy = array.copy()
        copy.flags.writeable = False
        return copy

    def _set_filter(self, k: int, j: int, new: FilterCoefficients) -> None:
        size = len(new.b)
        for array in (self._b, self._a, self._zi_unit, self._state_ext):
            array[:, k, j] = 0.0
        self._b[:size, k, j] = new.b
        self._a[:size, k, j] = new.a
        self._ba_tail[0, :, k, j] = self._b[1:, k, j]
        self._ba_tail[1, :, k, j] = -self._a[1:, k, j]
        self._zi_unit[:size - 1, k, j] = new.zi_unit
        self.last_input[k, j] = 0.0

    def _set_gains(self, j: int, design: ControllerDesign) -> None:
        config = design.config
        g = self._gains
        g['Kpi'][j], g['Kdi'][j] = config.Kpi, config.Kdi
        g['Kpt'][j], g['Kdt'][j] = config.Kpt, config.Kdt
        g['ff'][j], g['limit'][j] = config.feedforward, config.current_limit
        g['neg_limit'][j] = -config.current_limit
        # The single controller's per-tick constants: d current / d tau_d and 1 - Q's b0.
        g['slope'][j], g['q_gap'][j] = design.slope, design.q_gap

    def _prime(self, k: int, j, u) -> None:
        # Steady state for the constant input u (DiscreteFilter.prime), joints j.
        self._state[:, k, j] = self._zi_unit[:, k, j] * u
        self.last_input[k, j] = u

    def set_dob_enabled(self, index: int, enabled: bool) -> None:
        """Switch the DOB of joint ``index`` at the next tick, bumplessly (its
        ``configs[index].dob_enabled`` follows)."""
        j = self._index(index)
        if bool(enabled) != self._configs[j].dob_enabled:
            self.reconfigure_joints({j: self._configs[j].replace(dob_enabled=bool(enabled))})

    def reconfigure(self, index: int, config: ControllerConfig) -> None:
        """Use ``config`` for joint ``index`` from the next tick on (see :meth:`reconfigure_joints`)."""
        self.reconfigure_joints({index: config})

    def reconfigure_joints(self, changes: Mapping[int, ControllerConfig]) -> None:
        """Give some joints a new configuration from the next tick on, all or none.

        Per joint as DobImpedanceController.reconfigure: only the filters whose coefficients
        change are rebuilt (a change of Kpi, Kdi or the current limit swaps gains alone) and
        primed at steady state on their last input, the DOB estimate carried over;
        ``config.dob_enabled`` switches the DOB at the next tick, bumplessly. Every entry is
        checked before any is applied.

        Parameters
        ----------
        changes : mapping of int to ControllerConfig
            Joint index to its new configuration.

        Raises
        ------
        SeaParameterError
            If an index is out of range, a value is not a ControllerConfig or a config
            changes ``control_rate_hz`` (read-only: the filters are built for it).
        """
        checked = {}
        for index, config in changes.items():
            j = self._index(index)
            if not isinstance(config, ControllerConfig):
                raise SeaParameterError(f'joint {j}: config = {config!r} must be a '
                                        'ControllerConfig')
            if config.control_rate_hz != self.control_rate_hz:
                raise SeaParameterError(
                    f'joint {j}: control_rate_hz = {config.control_rate_hz:g} Hz cannot change '
                    f'at runtime (running at {self.control_rate_hz:g} Hz)')
            checked[j] = config
        configs = list(self._configs)
        for j, config in checked.items():
            if self._single is not None:
                self._single.reconfigure(config)
                self._designs[j] = self._single.design
            else:
                self._reconfigure_joint(j, config)
            configs[j] = config
            if config.dob_enabled != self._dob_requested[j]:
                self._dob_requested[j] = config.dob_enabled
                self._switch_pending = True
        self._dob_snapshot = self._frozen(self._dob_requested)
        self._configs = tuple(configs)

    def _reconfigure_joint(self, j: int, config: ControllerConfig) -> None:
        old = self._designs[j]
        new = self._designs[j] = old.updated(config)
        if new.derivative is not old.derivative:
            for k, coefficients in zip((D_ERROR, D_TORQUE), new.derivative):
                previous = self.last_input[k, j]
                self._set_filter(k, j, coefficients)
                self._prime(k, j, previous)
        if new.observer is not old.observer:
            tau_k = self.last_input[PN_INV_Q, j]
            estimate = self.last_estimate[j]
            for k, coefficients in zip((PN_INV_Q, Q, FADE), new.observer):
                self._set_filter(k, j, coefficients)
            # As at enable: both observer paths at steady state, offset so that
            # d_hat = Pn^-1 Q tau_k - Q tau_d starts from the estimate it had.
            self._prime(PN_INV_Q, j, tau_k)
            self._prime(Q, j, tau_k - estimate)
            if self.fading[j]:
                self._prime(FADE, j, estimate)
        self._set_gains(j, new)

    def _chosen(self, joints) -> np.ndarray:
        chosen = np.zeros(self._shape, dtype=bool)
        if joints is None:
            chosen[:] = True
        else:
            for index in np.atleast_1d(np.asarray(joints, dtype=object)).tolist():
                chosen[self._index(index)] = True
        return chosen

    def reset(self, joints=None) -> None:
        """Start some joints afresh, as a new DobImpedanceController of their config starts.

        Every filter of the joints at zero state and zero last input, the observer off (it
        switches on, primed, at the next tick if requested), no fading, a zero estimate;
        their configuration and DOB switch are kept. A node re-primes a joint this way when
        its sensor comes back after a fault.

        Parameters
        ----------
        joints : int or sequence of int, optional
            The joints to reset (default: all).
        """
        chosen = self._chosen(joints)
        if self._single is not None:
            if chosen[0]:
                self._single.reset()
            return
        self._state_ext[:, :, chosen] = 0.0
        self.last_input[:, chosen] = 0.0
        self.dob_on[chosen] = False
        self.fading[chosen] = False
        self.last_estimate = np.where(chosen, 0.0, self.last_estimate)
        if self._dob_requested[chosen].any():
            self._switch_pending = True
        self._update_modes()

    def prime(self, theta_L, tau_k, theta_ref=0.0, tau_ff=0.0, joints=None) -> None:
        """Set the derivative filters at rest on these signals, so the first tick has no kick.

        Parameters
        ----------
        theta_L, tau_k : array_like, shape (N,)
            Output angle [rad] and spring torque [N*m] of each joint.
        theta_ref, tau_ff : float or array_like, shape (N,)
            Reference angle [rad] and feed-forward torque [N*m].
        joints : int or sequence of int, optional
            Prime only these joints (default: all).
        """
        theta_L = self._joint_vector(theta_L, 'theta_L', scalar=False)
        tau_k = self._joint_vector(tau_k, 'tau_k', scalar=False)
        theta_ref = self._joint_vector(theta_ref, 'theta_ref')
        tau_ff = self._joint_vector(tau_ff, 'tau_ff')
        chosen = self._chosen(joints)
        if self._single is not None:
            if chosen[0]:
                self._single.prime(*map(_first, (theta_L, tau_k, theta_ref, tau_ff)))
            return
        error = theta_ref - theta_L
        torque = self._gains['Kpi'] * error + tau_ff - tau_k
        self._prime(D_ERROR, chosen, error[chosen])
        self._prime(D_TORQUE, chosen, torque[chosen])

    # -- the tick ---------------------------------------------------------------------------------

    def _joint_vector(self, value, name: str, scalar: bool = True) -> np.ndarray:
        if type(value) is np.ndarray and value.dtype == np.float64:
            array = value
        else:
            try:
                array = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f'{name} = {value!r:.80} must be numbers, one per joint '
                                 f'({len(self)})') from None
        if array.shape != self._shape and not (scalar and array.ndim == 0):
            what = 'a value or ' if scalar else ''
            raise ValueError(f'{name} = {_one_line(array)} has shape {array.shape}; expected '
                             f'{what}one value per joint, shape ({len(self)},)')
        return array

    def _step_single(self, theta_L, tau_k, theta_ref, tau_ff) -> BankOutput:
        # The one joint's controller on floats, its output as arrays of one.
        out = self._single.step(float(theta_L[0]), float(tau_k[0]), _first(theta_ref),
                                tau_ff=_first(tau_ff))
        return BankOutput(np.array((out.current,)), np.array((out.current_unlimited,)),
                          np.array((out.saturated,)), np.array((out.position_error,)),
                          np.array((out.impedance_torque,)),
                          np.array((out.disturbance_estimate,)),
                          np.array((out.torque_command,)), self._dob_snapshot)

    def _apply_switch(self, tau_k: np.ndarray) -> None:
        requested, on = self._dob_requested, self.dob_on
        enable = requested & ~on
        disable = on & ~requested
        if enable.any():
            # Zero estimate: both observer paths at steady state for tau_k; a joint still
            # fading hands its remaining estimate back to Q's path.
            self._prime(PN_INV_Q, enable, tau_k[enable])
            q_input = np.where(self.fading, tau_k - self._state[0, FADE], tau_k)
            self._prime(Q, enable, q_input[enable])
            self.fading &= ~enable
            on |= enable
        if disable.any():
            self._prime(FADE, disable, self.last_estimate[disable])
            self.fading |= disable
            on &= ~disable
        self._switch_pending = False
        self._update_modes()

    def _update_modes(self) -> None:
        # The cases of step() that need no np.where.
        self._any_fading = bool(self.fading.any())
        self._all_on = bool(self.dob_on.all())
        self._none_on = not self.dob_on.any()

    def step(self, theta_L, tau_k, theta_ref=0.0, *, tau_ff=0.0) -> BankOutput:
        """Compute one tick of every joint.

        Parameters
        ----------
        theta_L : array_like, shape (N,)
            Measured output angles [rad].
        tau_k : array_like, shape (N,)
            Measured spring torques [N*m].
        theta_ref : float or array_like, shape (N,)
            Reference output angles [rad].
        tau_ff : float or array_like, shape (N,), keyword-only
            Feed-forward torques added to the impedance torques [N*m]. (No reference
            velocity: it enters no term, as in DobImpedanceController.step.)

        Returns
        -------
        BankOutput
            Arrays of this tick alone (``dob_enabled`` read-only), never views of the state.

        Raises
        ------
        ValueError
            If an input does not have one value per joint (the message names it).
        """
        # Float arrays of the right shape and Python floats pass as they are (the checks
        # cost more than the arithmetic at small N).
        shape, f64 = self._shape, np.float64
        if type(theta_L) is not np.ndarray or theta_L.shape != shape or theta_L.dtype != f64:
            theta_L = self._joint_vector(theta_L, 'theta_L', scalar=False)
        if type(tau_k) is not np.ndarray or tau_k.shape != shape or tau_k.dtype != f64:
            tau_k = self._joint_vector(tau_k, 'tau_k', scalar=False)
        if type(theta_ref) is not float:
            theta_ref = self._joint_vector(theta_ref, 'theta_ref')
        no_feedforward = type(tau_ff) is float and tau_ff == 0.0
        if type(tau_ff) is not float:
            tau_ff = self._joint_vector(tau_ff, 'tau_ff')
        if self._single is not None:
            return self._step_single(theta_L, tau_k, theta_ref, tau_ff)
        if self._switch_pending:
            self._apply_switch(tau_k)
        Kpi, Kdi, _, Kdt, _, limit, neg_limit, slope, q_gap = self._constants
        _, _, _, free_q, free_fade = self._free
        all_on = self._all_on
        (inputs, outputs, inputs_start, outputs_start, fed, outputs_end,
         error, _, torque_error, tau_d, y_de, y_pq, y_dt, y_q, y_fade) = self._rows
        np.subtract(theta_ref, theta_L, out=error)
        inputs[PN_INV_Q] = tau_k
        # Outputs of d_error and Pn^-1 Q, whose inputs are known now: b0 u + s0.
        np.multiply(self._b0_start, inputs_start, out=outputs_start)
        outputs_start += self._free_start

        # Impedance PD, eq. (11), derivative filtered.
        tau_imp = Kpi * error + Kdi * y_de
        if not no_feedforward:
            tau_imp += tau_ff

        # DOB, Fig. 4: tau_d = tau_imp - (Pn^-1 Q tau_k - Q tau_d), solved for tau_d.
        if all_on:
            np.divide(tau_imp - y_pq + free_q, q_gap, out=tau_d)
        elif self._none_on and not self._any_fading:
            tau_d[...] = tau_imp
        else:
            tau_d[...] = tau_imp
            np.copyto(tau_d, (tau_imp - y_pq + free_q) / q_gap, where=self.dob_on)
            if self._any_fading:
                np.copyto(tau_d, tau_imp - free_fade, where=self.fading)

        # Torque PD, eq. (8), plus feed-forward FF = 1/(N kt): FF tau_d + Kpt (tau_d - tau_k)
        # + Kdt y_dt, the first two products in one call (rows D_TORQUE and Q are the torque
        # error and tau_d), y_dt the output of d_torque, as the outputs of Q: b0 u + s0.
        np.subtract(tau_d, tau_k, out=torque_error)
        np.multiply(self._b0_end, fed, out=outputs_end)
        outputs_end += self._free_end
        products = self._pd_gains * fed
        current_unlimited = products[1] + products[0]
        current_unlimited += Kdt * y_dt
        current = np.minimum(np.maximum(current_unlimited, neg_limit), limit)
        saturated = current != current_unlimited
        if np.count_nonzero(saturated):
            # Back-calculation: the torque command the limited current realises (adds
            # exactly 0 where the limit is not active); d_torque and Q are fed that one.
            tau_d += (current - current_unlimited) / slope
            np.subtract(tau_d, tau_k, out=torque_error)
            np.multiply(self._b0_end, fed, out=outputs_end)
            outputs_end += self._free_end
        if all_on:
            estimate = y_pq - y_q
        elif self._none_on and not self._any_fading:
            estimate = np.zeros(self._shape)
        else:
            estimate = y_pq - y_q
            if self._any_fading:
                np.copyto(estimate, free_fade, where=self.fading)
            estimate[~(self.dob_on | self.fading)] = 0.0

        # Transposed direct form II, all filters at once, in place (the views above follow):
        # s[i] <- b[i+1] u + s[i+1] - a[i+1] y (adding -(a y) is subtracting a y, bit for bit).
        # Every filter advances, also those the single controller holds still (Pn^-1 Q and Q
        # with the observer off, the fade copy when not fading): their state is dead until
        # they are primed again (on enable, on disable), and one update of all rows costs less
        # than keeping some.
        y_fade[...] = free_fade      # the fade copy's output for input 0
        terms = self._ba_tail * self._io
        advanced = terms[0] + self._s_next
        np.add(advanced, terms[1], out=self._state)
        self.last_input[...] = inputs

        if self._any_fading:
            faded = self.fading & (np.abs(estimate) < self.FADE_EPS) & \
                (np.abs(free_fade) < self.FADE_EPS)
            if faded.any():
                self.fading &= ~faded
                self._update_modes()
        self.last_estimate = estimate
        return BankOutput(current, current_unlimited, saturated, error.copy(), tau_imp,
                          estimate.copy(), tau_d.copy(), self._dob_snapshot)
