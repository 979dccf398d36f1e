"""The table of keys: every section and key of every model, the optional keys and their defaults.

One table for every model (SciPy's one validator, dask's one table of schedulers): the core models
(``joint``, ``joints``, ``state-space``), the robot model (``urdf``) and the tables every model
takes (``[guard]`` and the envelope's ``[environment]``, ``[uncertainty]``, ``[deployment]``).
:func:`check_keys` refuses an unknown section or key with the closest valid one.
"""

from __future__ import annotations

import difflib
from typing import Any

from ..defaults import (
    DEFAULT_EFFORT_WEIGHT,
    DEFAULT_FEEDFORWARD_METHOD,
    DEFAULT_GAMMA,
    DEFAULT_GAMMA_MARGIN,
    DEFAULT_NOISE,
    DEFAULT_POSITION_WEIGHT,
    DEFAULT_VELOCITY_WEIGHT,
)
from ..exceptions import ConfigError
from ..parameters import UNCERTAIN_PARAMETERS

__all__ = ["SCENARIO_KEYS", "ROBOT_SCENARIO_KEYS", "GUARD_KEYS", "JOINT_KEYS", "JOINTS_KEYS", "SS_KEYS",
           "URDF_KEYS", "ENVIRONMENT_KEYS", "UNCERTAINTY_KEYS", "DEPLOYMENT_KEYS",
           "ENVELOPE_KEYS", "EFFORT_REFERENCES", "COMMON_KEYS", "MODELS", "OPTIONAL", "DEFAULTS", "suggest", "check_keys"]

#: ``[scenario]`` of the joint models (:class:`~admittance.simulation.Scenario`).
SCENARIO_KEYS = {
    "duration", "rate", "force_amplitude", "force_frequency", "onset", "gravity", "step",
    "pulse_amplitude", "pulse_period", "pulse_width", "noise", "seed", "substeps",
}
#: ``[scenario]`` of a URDF model (:class:`~admittance.robots.simulate.RobotScenario`).
ROBOT_SCENARIO_KEYS = {"rate", "force_amplitude", "force_frequency", "push_duration", "payload", "hold", "duration",
                       "noise", "seed", "substeps"}
#: ``[guard]``: the exported controller's run-time guard (:class:`~admittance.export.runtime.GuardSettings`).
GUARD_KEYS = {"torque_limit", "torque_rate_limit", "period_tolerance"}

#: ``model = "joint"``: one joint, numbers.
JOINT_KEYS = {
    "plant": {"model", "inertia", "damping", "stiffness", "noise"},
    "desired": {"inertia", "damping", "stiffness"},
    "weights": {"position", "velocity", "effort", "effort_reference"},
    "robust": {"gamma", "gamma_margin"},
    "feedforward": {"method", "force_filter", "force_filter_order"},
    "scenario": SCENARIO_KEYS,
}
#: ``model = "joints"``: the same keys; matrices (lists of rows) instead of numbers.
JOINTS_KEYS = JOINT_KEYS
#: ``model = "state-space"``: the matrices of (6), (7), (9), (10); ``C1d``, ``Cdd`` optional ((9'), (7')).
SS_KEYS = {
    "plant": {"model", "A", "B1", "B2", "B3", "C1", "D13", "C3", "D31", "Cd"},
    "desired": {"Ad", "Bd", "C1d", "Cdd"},
    "robust": {"gamma", "gamma_margin"},
    "feedforward": {"method", "force_filter", "force_filter_order"},
    "scenario": SCENARIO_KEYS,
}
#: ``model = "urdf"``: a robot from a URDF file (:mod:`admittance.config.robot`).
URDF_KEYS = {
    "plant": {"model", "urdf", "robot", "pose", "locked_joints", "joint_damping", "rotor_inertia", "gear_ratio",
              "noise", "frame", "axes"},
    "desired": {"inertia", "damping", "stiffness"},
    "weights": {"position", "velocity", "effort", "null_position", "null_velocity", "effort_reference"},
    "robust": {"gamma", "gamma_margin"},
    "feedforward": {"method", "force_filter", "force_filter_order"},
    "scenario": ROBOT_SCENARIO_KEYS,
}
#: ``[environment]``: ranges of the environment on the interaction ports
#: (:class:`~admittance.envelope.box.EnvironmentBox`).
ENVIRONMENT_KEYS = {"mass", "damping", "stiffness"}
#: ``[uncertainty]``: ranges of the sweep's parameters (:data:`~admittance.parameters.UNCERTAIN_PARAMETERS`),
#: the payload's lever and a pose box (:class:`~admittance.envelope.declared.Uncertainty`).
UNCERTAINTY_KEYS = {*UNCERTAIN_PARAMETERS, "lever", "pose", "passivity_index", "align_stiffness"}
#: ``[deployment]``: how the controller runs (:class:`~admittance.envelope.box.Deployment`).
DEPLOYMENT_KEYS = {"rate", "delay_samples", "filter_cutoff", "filter_order", "hold"}
#: The tables of the declared operating envelope (each optional).
ENVELOPE_KEYS = {"environment": ENVIRONMENT_KEYS, "uncertainty": UNCERTAINTY_KEYS, "deployment": DEPLOYMENT_KEYS}

#: The values of ``weights.effort_reference`` (default ``"auto"``).
EFFORT_REFERENCES = ("auto", "absolute", "holding")
#: The tables every model takes.
COMMON_KEYS = {"guard": GUARD_KEYS, **ENVELOPE_KEYS}
#: ``plant.model`` -> its sections and keys (without :data:`COMMON_KEYS`).
MODELS = {"joint": JOINT_KEYS, "joints": JOINTS_KEYS, "state-space": SS_KEYS, "urdf": URDF_KEYS}
#: Keys that may be left out, with their :data:`DEFAULTS`.
OPTIONAL = {("plant", "noise"), ("weights", "position"), ("weights", "velocity"), ("weights", "effort"),
            ("robust", "gamma"), ("robust", "gamma_margin"), ("feedforward", "method")}
#: The default of each optional key.
DEFAULTS = {("plant", "noise"): DEFAULT_NOISE, ("weights", "position"): DEFAULT_POSITION_WEIGHT,
            ("weights", "velocity"): DEFAULT_VELOCITY_WEIGHT, ("weights", "effort"): DEFAULT_EFFORT_WEIGHT,
            ("robust", "gamma"): DEFAULT_GAMMA, ("robust", "gamma_margin"): DEFAULT_GAMMA_MARGIN,
            ("feedforward", "method"): DEFAULT_FEEDFORWARD_METHOD}


def suggest(key: str, valid: set[str]) -> str:
    """The tail of an "unknown key" message: the closest valid key, else the valid keys.

    Parameters
    ----------
    key
        What the user wrote.
    valid
        The valid keys.

    Returns
    -------
    str
        ``"; did you mean 'x'?"`` or ``"; valid keys: a, b, c"``.

    Examples
    --------
    >>> suggest("inertai", {"inertia", "damping"})
    "; did you mean 'inertia'?"
    """
    close = difflib.get_close_matches(key, sorted(valid), n=1, cutoff=0.5)
    return f"; did you mean '{close[0]}'?" if close else f"; valid keys: {', '.join(sorted(valid))}"


def check_keys(data: dict[str, Any], model: str) -> dict[str, set[str]]:
    """Check every section and key of a parsed document against the table of ``model``.

    Parameters
    ----------
    data
        The parsed TOML document.
    model
        Its ``plant.model`` (a key of :data:`MODELS`).

    Returns
    -------
    dict
        The model's schema: section -> its keys (the common tables included).

    Raises
    ------
    ConfigError
        An unknown section or key (with the closest valid one), or a section that is not a table.
    """
    schema = {**MODELS[model], **COMMON_KEYS}
    for section, body in data.items():
        if section not in schema:
            raise ConfigError(f"unknown section [{section}] for model {model!r}" + suggest(section, set(schema)), section)
        if not isinstance(body, dict):
            raise ConfigError(f"{section} must be a table ([{section}]); found {type(body).__name__}", section)
        for key in body:
            if key not in schema[section]:
                raise ConfigError(f"unknown key {section}.{key}" + suggest(key, schema[section]), f"{section}.{key}")
    return schema
