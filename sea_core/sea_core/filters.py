"""Discrete-time SISO filters with explicit state, one sample at a time.

The controller runs one tick per measurement, so it needs filters that take one sample and
expose their state (to prime it at steady state, reset it, copy it, replay it). The state
convention is scipy's transposed direct form II: the same as ``scipy.signal.lfilter`` and
``lfilter_zi``, so a test can compare sample by sample. The arithmetic is plain Python floats:
for a filter of order 1-3 that is several times faster per sample than numpy.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
import scipy.signal

__all__ = ['DiscreteFilter', 'FilterCoefficients', 'tustin']


def tustin(num: Sequence[float], den: Sequence[float], dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discretize a continuous transfer function with the bilinear (Tustin) transform.

    Parameters
    ----------
    num, den : sequence of float
        Continuous numerator and denominator, highest power of s first.
    dt : float > 0
        Sample period [s].

    Returns
    -------
    b, a : ndarray
        Discrete numerator and denominator in z^-1, ``a[0] == 1``, equal length.
    """
    b, a, _ = scipy.signal.cont2discrete((np.atleast_1d(num), np.atleast_1d(den)), dt,
                                         method='bilinear')
    b = np.atleast_1d(np.squeeze(b))
    a = np.atleast_1d(np.squeeze(a))
    b, a = b / a[0], a / a[0]
    size = max(len(a), len(b))
    return np.pad(b, (size - len(b), 0)), np.pad(a, (0, size - len(a)))


class FilterCoefficients(NamedTuple):
    """The coefficients of one discrete filter, immutable: what several filters (or a bank of
    them) built for one design share.

    Attributes
    ----------
    b, a : tuple of float
        Numerator and denominator in z^-1, ``a[0] == 1``, equal length (order + 1).
    zi_unit : tuple of float
        Steady-state transposed direct form II state for a unit constant input
        (``scipy.signal.lfilter_zi``), length order.
    """

    b: tuple[float, ...]
    a: tuple[float, ...]
    zi_unit: tuple[float, ...]

    @classmethod
    def from_continuous(cls, num: Sequence[float], den: Sequence[float],
                        dt: float) -> 'FilterCoefficients':
        """Tustin-discretize ``num/den`` (in s) at period ``dt`` [s]."""
        return DiscreteFilter.from_continuous(num, den, dt).coefficients


class DiscreteFilter:
    """y = (b0 + b1 z^-1 + ...)/(1 + a1 z^-1 + ...) u, in transposed direct form II.

    Each tick is split in two calls so that a loop through the filter's direct feed-through
    can be solved exactly (the DOB needs it): :meth:`output` gives y for an input u without
    changing the state, :meth:`advance` commits the input actually used.

    Parameters
    ----------
    b, a : sequence of float
        Discrete coefficients; ``a[0]`` must be nonzero (it is normalized to 1).
    """

    __slots__ = ('b', 'a', 'state', 'last_input', '_zi_unit')

    def __init__(self, b: Sequence[float], a: Sequence[float]):
        b = np.asarray(b, dtype=float)
        a = np.asarray(a, dtype=float)
        if a[0] == 0.0:
            raise ValueError(f'a[0] = {a[0]} must be nonzero')
        size = max(len(a), len(b))
        b = np.pad(b / a[0], (0, size - len(b)))
        a = np.pad(a / a[0], (0, size - len(a)))
        self.b = tuple(float(x) for x in b)
        self.a = tuple(float(x) for x in a)
        self._zi_unit = (tuple(float(x) for x in scipy.signal.lfilter_zi(b, a))
                         if size > 1 else ())
        self.state = [0.0] * (size - 1)
        self.last_input = 0.0

    @classmethod
    def from_continuous(cls, num: Sequence[float], den: Sequence[float],
                        dt: float) -> 'DiscreteFilter':
        """Tustin-discretize ``num/den`` (in s) at period ``dt`` [s]."""
        return cls(*tustin(num, den, dt))

    @classmethod
    def from_coefficients(cls, coefficients: FilterCoefficients) -> 'DiscreteFilter':
        """A filter at zero state with these (already normalized) coefficients."""
        self = cls.__new__(cls)
        self.b, self.a, self._zi_unit = coefficients
        self.state = [0.0] * len(self._zi_unit)
        self.last_input = 0.0
        return self

    @property
    def coefficients(self) -> FilterCoefficients:
        """``(b, a, zi_unit)``: what :meth:`from_coefficients` takes."""
        return FilterCoefficients(self.b, self.a, self._zi_unit)

    @property
    def feedthrough(self) -> float:
        """b0: the part of this tick's output proportional to this tick's input."""
        return self.b[0]

    @property
    def free_output(self) -> float:
        """The part of this tick's output due to the state alone (input zero)."""
        return self.state[0] if self.state else 0.0

    @property
    def zi_unit(self) -> tuple[float, ...]:
        """Steady-state state for a unit constant input (``lfilter_zi``); :meth:`prime` scales it."""
        return self._zi_unit

    def output(self, u: float) -> float:
        """Output for input ``u`` this tick, state unchanged."""
        return self.b[0] * u + (self.state[0] if self.state else 0.0)

    def advance(self, u: float) -> float:
        """Commit input ``u`` for this tick, update the state, return the output."""
        y = self.output(u)
        self.last_input = u
        state = self.state
        order = len(state)
        b, a = self.b, self.a
        for i in range(order - 1):
            state[i] = b[i + 1] * u + state[i + 1] - a[i + 1] * y
        if order:
            state[order - 1] = b[order] * u - a[order] * y
        return y

    def prime(self, u: float) -> None:
        """Set the state to the steady state for a constant input ``u`` (like ``lfilter_zi``)."""
        self.state = [z * u for z in self._zi_unit]
        self.last_input = u

    def reset(self) -> None:
        """Zero state."""
        self.state = [0.0] * len(self.state)
        self.last_input = 0.0
