"""The TOML configuration format.

A configuration describes one design problem. Two plant models exist:

``model = "joint"`` — one robot joint ``m θ'' + b θ' + k θ = u + d + τ``, ``y = θ + noise·n``::

    [plant]
    model = "joint"
    inertia = 1.2          # m  [N·m·s²/rad], > 0
    damping = 7.232        # b  [N·m·s/rad]
    stiffness = 10.0       # k  [N·m/rad] (negative: an unstable, inverted load)
    noise = 0.01           # angle-sensor noise scale [rad], > 0
    [desired]
    inertia = 0.24
    damping = 1.4464
    stiffness = 2.0
    [weights]              # z1 = [position·(θ-θ_d), velocity·(θ'-θ_d'), effort·u]
    position = 1000.0
    velocity = 10.0
    effort = 1.0
    [robust]
    gamma = "optimal"      # a number, or "optimal" (the default; the paper's file sets 11)
    gamma_margin = 0.01    # used with "optimal": design at (1 + margin)·gamma_opt, > 0
    [feedforward]          # the feed-forward design (14)
    method = "auto"        # "auto" (default), "kyp" or "cutting-plane"
    [scenario]             # simulation (admittance simulate); Section IV's values by default
    duration = 20.0        # [s]
    rate = 1000.0          # controller sampling rate [Hz]
    force_amplitude = 4.0  # τ = amplitude·sin(2π·frequency·t) [N·m]
    force_frequency = 0.5  # [Hz]
    onset = 10.0           # disturbance start [s]
    gravity = 20.0         # d = gravity·sin(θ) + step + pulse [N·m]
    step = -60.0
    pulse_amplitude = 90.0
    pulse_period = 0.6     # [s]
    pulse_width = 0.5      # duty cycle
    noise = 0.0            # angle-sensor noise standard deviation [rad]
    seed = 0

``model = "joints"`` — a ``k``-joint robot ``M q'' + B q' + K q = u + d + τ``
with the same keys, ``inertia``, ``damping``, ``stiffness`` given as ``k x k``
matrices (lists of rows; ``M`` symmetric positive definite, ``B`` and ``K``
symmetric) in ``[plant]`` and ``[desired]``, and ``noise`` and the weights as a
number or a list of ``k`` numbers.

``model = "urdf"`` — a robot from a URDF file linearized about a pose, with a
joint-space or a Cartesian admittance at a frame (see :mod:`admittance.robots.config`).

Every model takes an optional ``[guard]`` table, the run-time guard of the exported
controller (:class:`~admittance.export.runtime.GuardSettings`; absent: the guard is on,
with no saturation and no rate limit)::

    [guard]
    torque_limit = 87.0        # |u| <= limit [N·m]: a number or one per joint
    torque_rate_limit = 1000.0 # |du/dt| <= limit [N·m/s]: a number or one per joint
    period_tolerance = 0.5     # a step with |dt - T| > tolerance·T holds the state

``model = "state-space"`` — the matrices of (6), (7), (9), (10) given directly
(``[plant]`` takes ``A, B1, B2, B3, C1, D13, C3, D31, Cd``; ``[desired]`` takes
``Ad, Bd``; there is no ``[weights]`` section).

:func:`load_config` reads and validates a file; every error is a
:class:`~admittance.exceptions.ConfigError` naming the key at fault.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .builders import joint_problem, joints_problem, state_space_problem
from .defaults import (
    DEFAULT_EFFORT_WEIGHT,
    DEFAULT_FEEDFORWARD_METHOD,
    DEFAULT_GAMMA,
    DEFAULT_GAMMA_MARGIN,
    DEFAULT_NOISE,
    DEFAULT_POSITION_WEIGHT,
    DEFAULT_VELOCITY_WEIGHT,
)
from .exceptions import ConfigError, InvalidInputError
from .export.runtime import GuardSettings
from .limits import check_gamma, check_gamma_margin
from .problem import AdmittanceProblem
from .robots.config import URDF_KEYS
from .simulation import Scenario

if TYPE_CHECKING:  # pinocchio's module is imported only for a URDF model
    from .robots.simulate import RobotScenario

__all__ = ["DesignConfig", "load_config", "parse_config", "default_config_text", "feedforward_method",
           "DEFAULT_GAMMA_MARGIN"]


_SCENARIO_KEYS = {
    "duration", "rate", "force_amplitude", "force_frequency", "onset", "gravity", "step",
    "pulse_amplitude", "pulse_period", "pulse_width", "noise", "seed", "substeps",
}
_JOINT_KEYS = {
    "plant": {"model", "inertia", "damping", "stiffness", "noise"},
    "desired": {"inertia", "damping", "stiffness"},
    "weights": {"position", "velocity", "effort", "effort_reference"},
    "robust": {"gamma", "gamma_margin"},
    "feedforward": {"method"},
    "scenario": _SCENARIO_KEYS,
}
_SS_KEYS = {
    "plant": {"model", "A", "B1", "B2", "B3", "C1", "D13", "C3", "D31", "Cd"},
    "desired": {"Ad", "Bd", "C1d", "Cdd"},  # C1d, Cdd optional: (9'), (7'); default C1, Cd
    "robust": {"gamma", "gamma_margin"},
    "feedforward": {"method"},
    "scenario": _SCENARIO_KEYS,
}
_JOINTS_KEYS = _JOINT_KEYS  # the same keys; matrices (lists of rows) instead of numbers
_URDF_KEYS = URDF_KEYS  # a robot from a URDF file (admittance.robots.config)
_GUARD_KEYS = {"torque_limit", "torque_rate_limit", "period_tolerance"}  # every model (GuardSettings)
_MODELS = {"joint": _JOINT_KEYS, "joints": _JOINTS_KEYS, "state-space": _SS_KEYS, "urdf": _URDF_KEYS}
_OPTIONAL = {("plant", "noise"), ("weights", "position"), ("weights", "velocity"), ("weights", "effort"),
             ("robust", "gamma"), ("robust", "gamma_margin"), ("feedforward", "method")}
_DEFAULTS = {("plant", "noise"): DEFAULT_NOISE, ("weights", "position"): DEFAULT_POSITION_WEIGHT,
             ("weights", "velocity"): DEFAULT_VELOCITY_WEIGHT, ("weights", "effort"): DEFAULT_EFFORT_WEIGHT,
             ("robust", "gamma"): DEFAULT_GAMMA, ("robust", "gamma_margin"): DEFAULT_GAMMA_MARGIN,
             ("feedforward", "method"): DEFAULT_FEEDFORWARD_METHOD}


@dataclass(frozen=True)
class DesignConfig:
    """A validated configuration.

    Attributes
    ----------
    problem
        The design problem it describes.
    gamma_margin
        Relative margin above ``gamma_opt`` used when ``gamma = "optimal"``.
    source
        File name, or ``"<paper example>"``.
    scenario
        The simulation scenario (``[scenario]``; Section IV's by default; a
        :class:`~admittance.robots.simulate.RobotScenario` for ``model = "urdf"``).
    feedforward_method
        Method of the feed-forward design (14) (``[feedforward] method``: ``"auto"``,
        ``"kyp"`` or ``"cutting-plane"``; see :func:`admittance.feedforward.feedforward_design`).
    guard
        The exported controller's run-time guard (``[guard]``; the defaults when absent).
    """

    problem: AdmittanceProblem
    gamma_margin: float
    source: str
    scenario: "Scenario | RobotScenario"
    feedforward_method: str = DEFAULT_FEEDFORWARD_METHOD
    guard: GuardSettings = field(default_factory=GuardSettings)


def default_config_text() -> str:
    """The embedded paper example (the same text as ``examples/paper.toml``)."""
    return resources.files("admittance").joinpath("data/paper.toml").read_text(encoding="utf-8")


def _suggest(key: str, valid: set[str]) -> str:
    close = difflib.get_close_matches(key, sorted(valid), n=1, cutoff=0.5)
    return f"; did you mean '{close[0]}'?" if close else f"; valid keys: {', '.join(sorted(valid))}"


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key} must be a number; found {type(value).__name__} {value!r}", key)
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{key} must be finite; found {value!r}", key)
    return v


def _matrix(key: str, value: Any) -> list[list[float]]:
    if not isinstance(value, list) or not value or not all(isinstance(r, list) for r in value):
        raise ConfigError(f"{key} must be a matrix written as a list of rows, e.g. [[1.0, 0.0]]", key)
    rows = [[_number(f"{key}[{i}][{j}]", v) for j, v in enumerate(r)] for i, r in enumerate(value)]
    if len({len(r) for r in rows}) != 1:
        raise ConfigError(f"{key} has rows of different lengths: {[len(r) for r in rows]}", key)
    return rows


def parse_config(text: str, source: str = "<string>") -> DesignConfig:
    """Parse and validate configuration text.

    Parameters
    ----------
    text
        TOML text.
    source
        Name for messages.

    Raises
    ------
    ConfigError
        TOML syntax error (with its line), unknown section or key (with the
        closest valid one), missing key, wrong type, non-finite or
        non-positive physical parameter, wrong matrix shape.

    Examples
    --------
    >>> cfg = parse_config(default_config_text())
    >>> cfg.problem.plant.n, cfg.problem.gamma
    (2, 11.0)
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: TOML syntax error: {exc}") from None
    if not data:
        raise ConfigError(f"{source}: the file is empty; it needs at least [plant] and [desired]")
    plant = data.get("plant")
    if not isinstance(plant, dict):
        raise ConfigError(f"{source}: missing section [plant]", "plant")
    model = plant.get("model", "joint")
    if not isinstance(model, str) or model not in _MODELS:
        raise ConfigError(
            f"plant.model must be one of {', '.join(repr(m) for m in _MODELS)}; found {model!r}"
            + (_suggest(str(model), set(_MODELS)) if isinstance(model, str) else ""),
            "plant.model",
        )
    schema = {**_MODELS[model], "guard": _GUARD_KEYS}
    for section, body in data.items():
        if section not in schema:
            raise ConfigError(f"unknown section [{section}] for model {model!r}" + _suggest(section, set(schema)), section)
        if not isinstance(body, dict):
            raise ConfigError(f"{section} must be a table ([{section}]); found {type(body).__name__}", section)
        for key in body:
            if key not in schema[section]:
                raise ConfigError(f"unknown key {section}.{key}" + _suggest(key, schema[section]), f"{section}.{key}")

    def get(section: str, key: str) -> Any:
        body = data.get(section, {})
        if key in body:
            return body[key]
        if (section, key) in _OPTIONAL:
            return _DEFAULTS[(section, key)]
        raise ConfigError(f"missing key {section}.{key}", f"{section}.{key}")

    # Robots default to gamma = "optimal": a fixed default bound means nothing across robots.
    gamma_raw = get("robust", "gamma") if model != "urdf" or "gamma" in data.get("robust", {}) else "optimal"
    if isinstance(gamma_raw, str):
        if gamma_raw != "optimal":
            raise ConfigError(f'robust.gamma must be a positive number or "optimal"; found {gamma_raw!r}', "robust.gamma")
        gamma: float | str = "optimal"
    else:
        try:
            gamma = check_gamma(_number("robust.gamma", gamma_raw), "robust.gamma")
        except ConfigError:
            raise
        except InvalidInputError as exc:
            raise ConfigError(str(exc), "robust.gamma") from None
    try:
        margin = check_gamma_margin(_number("robust.gamma_margin", get("robust", "gamma_margin")),
                                    "robust.gamma_margin")
    except ConfigError:
        raise
    except InvalidInputError as exc:
        raise ConfigError(str(exc), "robust.gamma_margin") from None

    try:
        if model == "joint":
            vals = {}
            effort_reference = _effort_reference(data)
            for section, key in [("plant", "inertia"), ("plant", "damping"), ("plant", "stiffness"), ("plant", "noise"),
                                 ("desired", "inertia"), ("desired", "damping"), ("desired", "stiffness"),
                                 ("weights", "position"), ("weights", "velocity"), ("weights", "effort")]:
                name = f"{section}.{key}"
                v = _number(name, get(section, key))
                if key in ("inertia", "noise") or section == "weights":
                    if v <= 0:
                        raise ConfigError(f"{name} must be positive; found {v!r}", name)
                vals[name] = v
            problem = joint_problem(
                inertia=vals["plant.inertia"], damping=vals["plant.damping"], stiffness=vals["plant.stiffness"],
                noise=vals["plant.noise"], desired_inertia=vals["desired.inertia"],
                desired_damping=vals["desired.damping"], desired_stiffness=vals["desired.stiffness"],
                position_weight=vals["weights.position"], velocity_weight=vals["weights.velocity"],
                effort_weight=vals["weights.effort"], gamma=gamma, description=f"joint model from {source}",
                effort_reference=effort_reference,
            )
        elif model == "joints":
            mech = {}
            for section in ("plant", "desired"):
                for key in ("inertia", "damping", "stiffness"):
                    mech[f"{section}.{key}"] = _matrix(f"{section}.{key}", get(section, key))
            k = len(mech["plant.inertia"])

            def per_joint(name: str) -> Any:
                section, key = name.split(".")
                raw = get(section, key)
                vals = [_number(f"{name}[{i}]", v) for i, v in enumerate(raw)] if isinstance(raw, list) else [_number(name, raw)]
                if len(vals) not in (1, k):
                    raise ConfigError(f"{name} must be a number or a list of {k} numbers (one per joint); found {len(vals)}", name)
                if any(v <= 0 for v in vals):
                    raise ConfigError(f"{name} must be positive; found {raw!r}", name)
                return vals if len(vals) > 1 else vals[0]

            problem = joints_problem(
                inertia=mech["plant.inertia"], damping=mech["plant.damping"], stiffness=mech["plant.stiffness"],
                desired_inertia=mech["desired.inertia"], desired_damping=mech["desired.damping"],
                desired_stiffness=mech["desired.stiffness"], noise=per_joint("plant.noise"),
                position_weight=per_joint("weights.position"), velocity_weight=per_joint("weights.velocity"),
                effort_weight=per_joint("weights.effort"), gamma=gamma, description=f"{k}-joint model from {source}",
                effort_reference=_effort_reference(data),
            )
        elif model == "urdf":
            from .robots.config import urdf_problem_from_config

            problem = urdf_problem_from_config(data, source, gamma)
        else:
            mats = {k: _matrix(f"plant.{k}", get("plant", k)) for k in ("A", "B1", "B2", "B3", "C1", "D13", "C3", "D31", "Cd")}
            mats.update({k: _matrix(f"desired.{k}", get("desired", k)) for k in ("Ad", "Bd")})
            # Optional (9'), (7'): a desired model in coordinates of its own; default C1d = C1, Cdd = Cd.
            mats.update({k: _matrix(f"desired.{k}", data["desired"][k])
                         for k in ("C1d", "Cdd") if k in data.get("desired", {})})
            problem = state_space_problem(**mats, gamma=gamma, description=f"state-space model from {source}")
    except ConfigError:
        raise
    except InvalidInputError as exc:
        # Messages from the problem model name the matrix; prefix the section for the config user.
        raise ConfigError(f"{source}: {exc}") from None
    if model == "urdf":
        from .robots.config import robot_scenario_from_config

        scenario: Any = robot_scenario_from_config(data.get("scenario", {}))
    else:
        scenario = _scenario(data.get("scenario", {}))
    method = feedforward_method(get("feedforward", "method"), "feedforward.method")
    try:
        guard = GuardSettings.from_table(data.get("guard", {}))
    except InvalidInputError as exc:
        raise ConfigError(str(exc), "guard") from None
    return DesignConfig(problem=problem, gamma_margin=margin, source=source, scenario=scenario,
                        feedforward_method=method, guard=guard)


def feedforward_method(value: Any, name: str) -> str:
    """``value`` checked against the feed-forward methods (did-you-mean message otherwise).

    Parameters
    ----------
    value
        The requested method.
    name
        The key or option named in the message (``feedforward.method``, ``--method``).

    Returns
    -------
    str
        ``"auto"``, ``"kyp"`` or ``"cutting-plane"``.

    Raises
    ------
    ConfigError
        For anything else.
    """
    from .feedforward import METHODS

    if not isinstance(value, str) or value not in METHODS:
        hint = _suggest(value, set(METHODS)) if isinstance(value, str) else ""
        if hint.startswith("; valid keys"):
            hint = ""
        raise ConfigError(f"{name} must be one of {', '.join(map(repr, METHODS))}; found {value!r}{hint}", name)
    return value


def _effort_reference(data: dict[str, Any]) -> str:
    """``weights.effort_reference``: ``"auto"`` (default), ``"absolute"`` (the paper's (9)) or ``"holding"``."""
    raw = data.get("weights", {}).get("effort_reference", "auto")
    if raw not in ("auto", "absolute", "holding"):
        raise ConfigError(f'weights.effort_reference must be "auto", "absolute" or "holding"; found {raw!r}',
                          "weights.effort_reference")
    return raw


def _scenario(body: dict[str, Any]) -> Scenario:
    values: dict[str, Any] = {}
    for key, raw in body.items():
        name = f"scenario.{key}"
        if key in ("seed", "substeps"):
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise ConfigError(f"{name} must be an integer; found {raw!r}", name)
            values[key] = raw
        else:
            values[key] = _number(name, raw)
    for key in ("duration", "rate", "pulse_period"):
        if key in values and values[key] <= 0:
            raise ConfigError(f"scenario.{key} must be positive; found {values[key]!r}", f"scenario.{key}")
    try:
        return Scenario(**values)
    except InvalidInputError as exc:
        raise ConfigError(f"scenario: {exc}", "scenario") from None


def load_config(path: str | Path | None) -> DesignConfig:
    """Read a configuration file, or the embedded paper example when ``path`` is ``None``.

    Parameters
    ----------
    path : str, Path or None
        The TOML file, or ``None`` for the embedded paper example.

    Raises
    ------
    ConfigError
        Missing or unreadable file, not UTF-8 text, or any :func:`parse_config` error.
    """
    if path is None:
        return parse_config(default_config_text(), "<paper example>")
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except IsADirectoryError:
        raise ConfigError(f"config path is a directory, not a file: {p}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config file {p}: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{p} is not a UTF-8 text file (binary data?)") from None
    if "\x00" in text:
        raise ConfigError(f"{p} is not a text file (it contains NUL bytes)")
    return parse_config(text, str(p))
