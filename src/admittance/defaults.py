"""Default values of the design's user-facing parameters, defined once.

The problem builders (:mod:`admittance.problem`), the robust design
(:mod:`admittance.robust`), the configuration format (:mod:`admittance.config`)
and the command line read their defaults from here, so that a default written in
a TOML file, a keyword argument and the documentation cannot disagree. This
module imports nothing.
"""

from __future__ import annotations

__all__ = ["DEFAULT_GAMMA", "DEFAULT_GAMMA_MARGIN", "DEFAULT_NOISE", "DEFAULT_POSITION_WEIGHT",
           "DEFAULT_VELOCITY_WEIGHT", "DEFAULT_EFFORT_WEIGHT", "DEFAULT_FEEDFORWARD_METHOD", "DEFAULT_MAX_CELLS"]

#: The H-infinity bound requested when none is given: the smallest feasible one, ``gamma_opt``, plus
#: :data:`DEFAULT_GAMMA_MARGIN` (Section IV's example uses ``gamma = 11``, just above its ``gamma_opt = 10.88``).
DEFAULT_GAMMA: float | str = "optimal"
#: Default relative margin above ``gamma_opt`` for ``gamma="optimal"``: the central controller degenerates at
#: ``gamma_opt`` (``Z`` or ``P1`` blow up), 1 % keeps it well conditioned at a 1 % cost in the bound.
DEFAULT_GAMMA_MARGIN = 0.01
#: Angle-sensor noise scale of Section IV (``D31``), per joint.
DEFAULT_NOISE = 0.01
#: Weight on the position tracking error in ``z1`` (Section IV).
DEFAULT_POSITION_WEIGHT = 1000.0
#: Weight on the velocity tracking error in ``z1`` (Section IV).
DEFAULT_VELOCITY_WEIGHT = 10.0
#: Weight on the control effort in ``z1`` (Section IV).
DEFAULT_EFFORT_WEIGHT = 1.0
#: Method of the feed-forward design (14): ``"auto"`` picks the KYP program or the cutting-plane method by size.
DEFAULT_FEEDFORWARD_METHOD = "auto"

#: Cells a box certificate (:func:`admittance.envelope.box_stability`) may evaluate by default: the paper's full
#: box of issue #23 needs 83,000 on its worst vertex plant (about 3 ms each); an unstable box is usually named
#: within its first cells.
DEFAULT_MAX_CELLS = 200_000
