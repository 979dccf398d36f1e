"""The one ``[scenario]`` parser: the joint models' :class:`~admittance.simulation.Scenario` and a URDF
model's :class:`~admittance.robots.simulate.RobotScenario`.

``seed`` and ``substeps`` are integers, every other key a number (:func:`~admittance.config.values.number`);
the scenario class checks the rest and its error becomes a :class:`~admittance.exceptions.ConfigError`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ..exceptions import ConfigError
from ..simulation import Scenario
from .values import integer, keyed, number

if TYPE_CHECKING:  # pinocchio's module is imported only for a URDF model
    from ..robots.simulate import RobotScenario

__all__ = ["scenario_from_table", "INTEGER_KEYS", "POSITIVE_KEYS"]

#: Keys that are integers.
INTEGER_KEYS = ("seed", "substeps")
#: Keys of the joint models' scenario that must be positive (named here, before the scenario's own checks).
POSITIVE_KEYS = ("duration", "rate", "pulse_period")


def scenario_from_table(body: dict[str, Any], robot: bool = False) -> "Scenario | RobotScenario":
    """The scenario of a ``[scenario]`` table (keys already checked against the table of keys).

    Parameters
    ----------
    body
        The table.
    robot
        ``True`` for a ``model = "urdf"`` configuration: a
        :class:`~admittance.robots.simulate.RobotScenario` (it names its keys itself);
        else a :class:`~admittance.simulation.Scenario`.

    Returns
    -------
    Scenario or RobotScenario

    Raises
    ------
    ConfigError
        A value of the wrong type or out of range, naming the key.

    Examples
    --------
    >>> scenario_from_table({"duration": 30, "seed": 3}).duration
    30.0
    """
    values: dict[str, Any] = {}
    for key, raw in body.items():
        name = f"scenario.{key}"
        values[key] = integer(name, raw) if key in INTEGER_KEYS else number(name, raw)
    if robot:
        from ..robots.simulate import RobotScenario

        with keyed("scenario"):
            return RobotScenario(**values)
    for key in POSITIVE_KEYS:
        if key in values and values[key] <= 0:
            raise ConfigError(f"scenario.{key} must be positive; found {values[key]!r}", f"scenario.{key}")
    with keyed("scenario", "scenario: "):
        return Scenario(**values)
