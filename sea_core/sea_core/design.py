"""The controller's continuous blocks, as polynomial ratios in s (numpy only).

The derivative filter, Pn^-1 of eq. (9) and the DOB's Q of eq. (10): what the discrete
controller Tustin-discretizes and what the closed-loop model (:mod:`sea_core.model`, which
re-exports them) builds the loop of eqs. (14)-(15) from. Kept apart from the model so that the
controller that runs in the loop does not load python-control.

Polynomials are numpy coefficient arrays, highest power of s first.
"""

from __future__ import annotations

import math

import numpy as np

from .params import PlantParameters

__all__ = ['filtered_derivative', 'pn_inverse', 'dob_filter']

Poly = np.ndarray


def _poly(*coefficients: float) -> Poly:
    return np.atleast_1d(np.asarray(coefficients, dtype=float))


def filtered_derivative(cutoff: float | None) -> tuple[Poly, Poly]:
    """The derivative term's operator: ``s`` or ``s wf / (s + wf)``.

    Parameters
    ----------
    cutoff : float > 0 or None
        Filter cutoff wf [rad/s]; None for the ideal derivative the paper's equations use.

    Returns
    -------
    num, den : ndarray
    """
    if cutoff is None:
        return _poly(1.0, 0.0), _poly(1.0)
    return _poly(cutoff, 0.0), _poly(1.0, cutoff)


def pn_inverse(nominal: PlantParameters, Kpt: float, Kdt: float) -> tuple[Poly, Poly]:
    """Inverse of the nominal fixed-output torque loop, eq. (9).

    Parameters
    ----------
    nominal : PlantParameters
        Nominal plant (J_L is irrelevant: the output is fixed).
    Kpt : float
        Torque proportional gain [A/(N*m)].
    Kdt : float
        Torque derivative gain [A*s/(N*m)].

    Returns
    -------
    num, den : ndarray
        Pn^-1(s); improper (second over first order), DC gain 1.
    """
    p = nominal
    nkk = p.N * p.kt * p.k
    num = _poly(p.N ** 2 * p.Jm, p.N ** 2 * p.bm + nkk * Kdt, p.k + nkk * Kpt)
    den = _poly(nkk * Kdt, p.k + nkk * Kpt)
    return num, den


def dob_filter(wq: float) -> tuple[Poly, Poly]:
    """Second-order Butterworth low-pass Q(s) of the DOB, eq. (10), cutoff ``wq`` [rad/s]."""
    return _poly(1.0), _poly(1.0 / wq ** 2, math.sqrt(2.0) / wq, 1.0)
