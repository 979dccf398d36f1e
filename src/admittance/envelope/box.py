"""The declared operating envelope: the environment on the ports and the deployment (issue #23, item 1).

Two frozen dataclasses, validated once at construction:

* :class:`EnvironmentBox` — per interaction port, the ranges ``(low, high)`` of the person's or
  contact's mass, damping and stiffness (units as the port: kg, N s/m, N/m for a Cartesian
  port; kg m^2, N m s/rad, N m/rad for a joint). The environment on port ``i`` is
  ``w2_i = -(m_i v_i' + d_i v_i + k_i p_i)`` (a passive mass-damper-spring; ``v = z2``, ``p``
  its integral);
* :class:`Deployment` — the rate, the computational delay (0 or 1 sample between the
  measurement and the new ``u``), the force-sensor low-pass (cut-off and order, or none) and
  the hold on ``u`` (zero-order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from ..exceptions import InvalidInputError
from ..validation import below_nyquist, rate_value

__all__ = ["EnvironmentBox", "Deployment", "HOLDS", "Range", "unit_suffixes"]

#: A closed interval ``(low, high)``.
Range = tuple[float, float]

#: Holds on ``u`` the analysis models.
HOLDS = ("zoh",)


def _ranges(name: str, value: Range | Sequence[Range], ports: int | None) -> tuple[Range, ...]:
    """``value`` as one ``(low, high)`` per port (a single pair is one port), checked."""
    try:
        seq = list(value)  # type: ignore[arg-type]
    except TypeError:
        raise InvalidInputError(f"{name} must be a range (low, high) or one per port; found {value!r}") from None
    if len(seq) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in seq):
        seq = [tuple(seq)]
    out = []
    for i, r in enumerate(seq):
        try:
            lo, hi = (float(v) for v in r)
        except (TypeError, ValueError):
            raise InvalidInputError(f"{name}[{i}] must be a pair (low, high) of numbers; found {r!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            raise InvalidInputError(
                f"{name}[{i}] must satisfy 0 <= low <= high (finite; a passive environment); found ({lo!r}, {hi!r})")
        out.append((lo, hi))
    if not out:
        raise InvalidInputError(f"{name} is empty: give one range (low, high) per interaction port")
    if ports is not None and len(out) != ports:
        raise InvalidInputError(f"{name} has {len(out)} ranges; expected one per port ({ports})")
    return tuple(out)


def unit_suffixes(units: dict[str, str] | None) -> dict[str, str]:
    """``" kg"``-style suffixes for ``"mass"``, ``"damping"``, ``"stiffness"`` (empty where no unit is given).

    Parameters
    ----------
    units
        Unit per quantity, or ``None``.
    """
    given = units or {}
    return {q: (f" {given[q]}" if given.get(q) else "") for q in ("mass", "damping", "stiffness")}


@dataclass(frozen=True)
class EnvironmentBox:
    """Ranges of the environment's mass, damping and stiffness on each interaction port.

    Parameters
    ----------
    mass, damping, stiffness
        One ``(low, high)`` per port (a single pair for a one-port problem), ``0 <= low <= high``;
        units as the port.

    Examples
    --------
    >>> box = EnvironmentBox(mass=(0.0, 1.0), damping=(0.0, 5.0), stiffness=(0.0, 1e3))
    >>> box.ports, box.mass
    (1, ((0.0, 1.0),))
    >>> EnvironmentBox.uniform(2, mass=(0.0, 2.0)).stiffness
    ((0.0, 0.0), (0.0, 0.0))
    """

    mass: tuple[Range, ...]
    damping: tuple[Range, ...]
    stiffness: tuple[Range, ...]

    def __post_init__(self) -> None:
        mass = _ranges("mass", self.mass, None)
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "damping", _ranges("damping", self.damping, len(mass)))
        object.__setattr__(self, "stiffness", _ranges("stiffness", self.stiffness, len(mass)))

    @classmethod
    def uniform(cls, ports: int, mass: Range = (0.0, 0.0), damping: Range = (0.0, 0.0),
                stiffness: Range = (0.0, 0.0)) -> "EnvironmentBox":
        """The same ranges on every one of ``ports`` ports.

        Parameters
        ----------
        ports
            Number of interaction ports.
        mass, damping, stiffness
            The ranges ``(low, high)``.
        """
        if not isinstance(ports, int) or ports < 1:
            raise InvalidInputError(f"ports must be a positive integer; found {ports!r}")
        return cls((tuple(mass),) * ports, (tuple(damping),) * ports, (tuple(stiffness),) * ports)  # type: ignore[arg-type]

    @property
    def ports(self) -> int:
        """Number of interaction ports."""
        return len(self.mass)

    def describe(self, units: dict[str, str] | None = None) -> str:
        """One line: the ranges per port (``port 0: mass [0, 1] kg, damping [0, 5] N s/m, ...``).

        Parameters
        ----------
        units
            Unit of ``"mass"``, ``"damping"`` and ``"stiffness"`` (empty or absent: none).
        """
        u = unit_suffixes(units)

        def pair(r: Range) -> str:
            return f"[{r[0]:g}, {r[1]:g}]"

        return "; ".join(f"port {i}: mass {pair(self.mass[i])}{u['mass']}, damping {pair(self.damping[i])}"
                         f"{u['damping']}, stiffness {pair(self.stiffness[i])}{u['stiffness']}"
                         for i in range(self.ports))

    def bounds(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Lower and upper corners as ``(m_1..m_q, d_1..d_q, k_1..k_q)``."""
        rs = (*self.mass, *self.damping, *self.stiffness)
        return tuple(r[0] for r in rs), tuple(r[1] for r in rs)


@dataclass(frozen=True)
class Deployment:
    """How the controller runs: rate, computational delay, force-sensor filter and hold.

    Parameters
    ----------
    rate
        Sampling rate [Hz].
    delay_samples
        Samples between the measurement and the new ``u``: 0 (``u[k]`` from the samples at
        ``t_k`` is applied at ``t_k``) or 1 (applied at ``t_{k+1}``).
    filter_cutoff
        Cut-off [Hz] of the force sensor's continuous low-pass (a Butterworth filter of
        ``filter_order``, unit DC gain, before the sampler), below the Nyquist frequency
        ``rate / 2``, or ``None`` for none.
    filter_order
        Order of that filter (ignored without a cut-off).
    hold
        The hold on ``u``: ``"zoh"`` (the only one modelled).

    Examples
    --------
    >>> Deployment(1000.0).period
    0.001
    """

    rate: float
    delay_samples: int = 0
    filter_cutoff: float | None = None
    filter_order: int = 2
    hold: str = "zoh"

    def __post_init__(self) -> None:
        object.__setattr__(self, "rate", rate_value("rate", self.rate))
        if self.delay_samples not in (0, 1) or isinstance(self.delay_samples, bool):
            raise InvalidInputError(f"delay_samples must be 0 or 1; found {self.delay_samples!r}")
        if self.filter_cutoff is not None:
            object.__setattr__(self, "filter_cutoff", below_nyquist(
                "filter_cutoff", rate_value("filter_cutoff", self.filter_cutoff), self.rate))
        if not isinstance(self.filter_order, int) or isinstance(self.filter_order, bool) or not 1 <= self.filter_order <= 8:
            raise InvalidInputError(f"filter_order must be an integer from 1 to 8; found {self.filter_order!r}")
        if self.hold not in HOLDS:
            raise InvalidInputError(f"hold must be one of {HOLDS}; found {self.hold!r}")

    @property
    def period(self) -> float:
        """Sampling period [s]."""
        return 1.0 / self.rate

    def describe(self) -> str:
        """One line: rate, delay, filter and hold."""
        filt = ("no force filter" if self.filter_cutoff is None else
                f"force low-pass {self.filter_cutoff:g} Hz (Butterworth, order {self.filter_order})")
        return f"{self.rate:g} Hz, {self.delay_samples} sample(s) of delay, {filt}, zero-order hold on u"
