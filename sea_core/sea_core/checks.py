"""The stability check of a controller parameter set (eqs. (14)-(15), continuous and discrete).

What the controller node runs on every parameter set before it applies it (and the fuzz and
map tools on their own): it builds the closed-loop model, so it loads python-control, which
the controller itself (:mod:`sea_core.controller`) does not.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .controller import ControllerDesign, DobImpedanceController
from .model import ClosedLoopModel, discrete_stability
from .params import SeaParameterError, controller_from_mapping
from .supervisor import LIMIT_DEFAULTS

__all__ = ['check_controller_values']


def check_controller_values(values: dict, previous: ControllerDesign | None = None) -> None:
    """Refuse a parameter set that is invalid or makes the closed loop unstable.

    Two checks, for the node's nominal plant and the DOB state of the set: the continuous
    closed loop of eqs. (14)-(15) with the derivative filters, and the loop as it runs, in
    discrete time at the control rate (sampling destabilises gains the continuous model
    accepts). Marginal stability (a free load, e.g. Kpi = Kdi = 0 for transparency) is
    accepted.

    A check that cannot reach a verdict (a numerical failure of any kind) refuses the set
    too: a parameter set never ends the node.

    Parameters
    ----------
    values : mapping
        One joint's parameters under their plain names (``nominal.*`` for the plant; a
        missing row: its default).
    previous : ControllerDesign, optional
        The design the joint runs now: the filters a change does not enter are taken from it
        rather than discretized again (a change of Kpi or Kdi builds none).

    Raises
    ------
    SeaParameterError
        With the gains and the offending pole in the message.
    """
    low = values.get('position_min', LIMIT_DEFAULTS['position_min'])
    high = values.get('position_max', LIMIT_DEFAULTS['position_max'])
    if not low < high:
        raise SeaParameterError(f'position_min = {low:g} rad must be < position_max = '
                                f'{high:g} rad')
    config = controller_from_mapping(values, others='ignore')
    gains = (f'Kpi = {config.Kpi:g}, Kdi = {config.Kdi:g}, Kpt = {config.Kpt:g}, '
             f'Kdt = {config.Kdt:g}, wq = {config.wq:g} with dob_enabled = '
             f'{str(config.dob_enabled).lower()}')
    try:
        with warnings.catch_warnings(), np.errstate(over='raise', invalid='raise',
                                                    divide='raise'):
            # A warning (scipy's LinAlgWarning: an ill-conditioned matrix in the Tustin
            # discretization, e.g. Kdt = 1e-300) means the verdict cannot be trusted either.
            warnings.simplefilter('error')
            _check_stability(config, gains, previous)
    except SeaParameterError:
        raise
    except Exception as error:      # noqa: BLE001 - any failure is a refusal, never a crash
        first = str(error).splitlines()[0] if str(error) else ''
        raise SeaParameterError(
            f'{gains}: the stability check failed numerically '
            f'({type(error).__name__}: {first}), so the set is refused') from None


def _check_stability(config, gains: str, previous: ControllerDesign | None) -> None:
    # The controller this set builds, one tick from rest: its discrete filters must be
    # finite (Tustin of extreme but in-range values can overflow), or applying the set
    # after it was accepted would fail.
    probe = DobImpedanceController(
        ControllerDesign.of(config) if previous is None else previous.updated(config))
    probe.prime(0.0, 0.0)
    if not math.isfinite(probe.step(0.0, 1.0, 0.0).current):
        raise FloatingPointError('the discretized controller is not finite')
    verdict, pole = ClosedLoopModel(config.nominal, config, derivative_filters=True).stability()
    if verdict == 'unstable':
        raise SeaParameterError(
            f'{gains} make the closed loop of eqs. (14)-(15) unstable for the nominal plant: '
            f'pole at s = {pole.real:.4g}{pole.imag:+.4g}j rad/s')
    verdict, pole = discrete_stability(config.nominal, config)
    if verdict == 'unstable':
        raise SeaParameterError(
            f'{gains} make the closed loop (14)-(15) unstable at {config.control_rate_hz:g} Hz '
            f'for the nominal plant: discrete pole at z = {pole.real:.4g}{pole.imag:+.4g}j, '
            f'|z| = {abs(pole):.4g} > 1')
