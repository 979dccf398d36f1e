"""The core of the TOML configuration: :class:`DesignConfig`, :func:`parse_config`, :func:`load_config`.

The format is described in :mod:`admittance.config`; the keys are :mod:`admittance.config.keys`,
the values are validated by :mod:`admittance.config.values`, a URDF model is built by
:mod:`admittance.config.robot` and ``[scenario]`` is read by :mod:`admittance.config.scenario`.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..builders import joint_problem, joints_problem, state_space_problem
from ..defaults import DEFAULT_FEEDFORWARD_METHOD, DEFAULT_GAMMA_MARGIN
from ..envelope.declared import Envelope
from ..exceptions import ConfigError
from ..export.runtime import GuardSettings
from ..feedforward.force_filter import with_force_filter
from ..limits import check_gamma, check_gamma_margin
from ..problem import AdmittanceProblem
from ..simulation import Scenario
from .envelope import envelope_from_tables
from .keys import DEFAULTS, EFFORT_REFERENCES, MODELS, OPTIONAL, check_keys, suggest
from .robot import urdf_problem_from_config
from .scenario import scenario_from_table
from .values import choice, integer, keyed, matrix, number

if TYPE_CHECKING:  # pinocchio's module is imported only for a URDF model
    from ..robots.simulate import RobotScenario

__all__ = ["DesignConfig", "load_config", "parse_config", "default_config_text", "feedforward_method",
           "DEFAULT_GAMMA_MARGIN"]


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
    envelope
        The declared operating envelope (``[environment]``, ``[uncertainty]``, ``[deployment]``;
        :mod:`admittance.config.envelope`), or ``None`` when none of its tables is given.
    """

    problem: AdmittanceProblem
    gamma_margin: float
    source: str
    scenario: "Scenario | RobotScenario"
    feedforward_method: str = DEFAULT_FEEDFORWARD_METHOD
    guard: GuardSettings = field(default_factory=GuardSettings)
    envelope: Envelope | None = None


def default_config_text() -> str:
    """The embedded paper example (the same text as ``examples/paper.toml``)."""
    return resources.files("admittance").joinpath("data/paper.toml").read_text(encoding="utf-8")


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
    if not isinstance(model, str) or model not in MODELS:
        raise ConfigError(
            f"plant.model must be one of {', '.join(repr(m) for m in MODELS)}; found {model!r}"
            + (suggest(str(model), set(MODELS)) if isinstance(model, str) else ""),
            "plant.model",
        )
    check_keys(data, model)

    def get(section: str, key: str) -> Any:
        body = data.get(section, {})
        if key in body:
            return body[key]
        if (section, key) in OPTIONAL:
            return DEFAULTS[(section, key)]
        raise ConfigError(f"missing key {section}.{key}", f"{section}.{key}")

    # Robots default to gamma = "optimal": a fixed default bound means nothing across robots.
    gamma_raw = get("robust", "gamma") if model != "urdf" or "gamma" in data.get("robust", {}) else "optimal"
    if isinstance(gamma_raw, str):
        if gamma_raw != "optimal":
            raise ConfigError(f'robust.gamma must be a positive number or "optimal"; found {gamma_raw!r}', "robust.gamma")
        gamma: float | str = "optimal"
    else:
        with keyed("robust.gamma"):
            gamma = check_gamma(number("robust.gamma", gamma_raw), "robust.gamma")
    with keyed("robust.gamma_margin"):
        margin = check_gamma_margin(number("robust.gamma_margin", get("robust", "gamma_margin")),
                                    "robust.gamma_margin")

    def effort() -> str:
        return choice("weights.effort_reference", data.get("weights", {}).get("effort_reference", "auto"),
                      EFFORT_REFERENCES)

    # Messages from the problem model name the matrix; prefix the file for the config user.
    with keyed(None, f"{source}: "):
        if model == "joint":
            vals = {}
            effort_reference = effort()
            for section, key in [("plant", "inertia"), ("plant", "damping"), ("plant", "stiffness"), ("plant", "noise"),
                                 ("desired", "inertia"), ("desired", "damping"), ("desired", "stiffness"),
                                 ("weights", "position"), ("weights", "velocity"), ("weights", "effort")]:
                name = f"{section}.{key}"
                v = number(name, get(section, key))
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
                    mech[f"{section}.{key}"] = matrix(f"{section}.{key}", get(section, key))
            k = len(mech["plant.inertia"])

            def per_joint(name: str) -> Any:
                section, key = name.split(".")
                raw = get(section, key)
                vals = [number(f"{name}[{i}]", v) for i, v in enumerate(raw)] if isinstance(raw, list) else [number(name, raw)]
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
                effort_reference=effort(),
            )
        elif model == "urdf":
            problem = urdf_problem_from_config(data, source, gamma)
        else:
            mats = {k: matrix(f"plant.{k}", get("plant", k)) for k in ("A", "B1", "B2", "B3", "C1", "D13", "C3", "D31", "Cd")}
            mats.update({k: matrix(f"desired.{k}", get("desired", k)) for k in ("Ad", "Bd")})
            # Optional (9'), (7'): a desired model in coordinates of its own; default C1d = C1, Cdd = Cd.
            mats.update({k: matrix(f"desired.{k}", data["desired"][k])
                         for k in ("C1d", "Cdd") if k in data.get("desired", {})})
            problem = state_space_problem(**mats, gamma=gamma, description=f"state-space model from {source}")
    scenario = scenario_from_table(data.get("scenario", {}), robot=model == "urdf")
    method = feedforward_method(get("feedforward", "method"), "feedforward.method")
    ff = data.get("feedforward", {})
    if "force_filter" in ff:  # the feed-forward acts on a low-pass of the force (admittance.feedforward.force_filter)
        with keyed("feedforward.force_filter"):
            cutoff = number("feedforward.force_filter", ff["force_filter"])
            order = integer("feedforward.force_filter_order", ff.get("force_filter_order", 1))
            if cutoff <= 0:
                raise ConfigError(f"feedforward.force_filter is the filter's cut-off [Hz] and must be positive; "
                                  f"found {cutoff!r}", "feedforward.force_filter")
            problem = with_force_filter(problem, cutoff, order)
    elif "force_filter_order" in ff:
        raise ConfigError("feedforward.force_filter_order needs feedforward.force_filter (the cut-off [Hz])",
                          "feedforward.force_filter_order")
    with keyed("guard"):
        guard = GuardSettings.from_table(data.get("guard", {}))
    envelope = envelope_from_tables(data, problem, model)
    return DesignConfig(problem=problem, gamma_margin=margin, source=source, scenario=scenario,
                        feedforward_method=method, guard=guard, envelope=envelope)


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
    from ..feedforward import METHODS

    if not isinstance(value, str) or value not in METHODS:
        hint = suggest(value, set(METHODS)) if isinstance(value, str) else ""
        if hint.startswith("; valid keys"):
            hint = ""
        raise ConfigError(f"{name} must be one of {', '.join(map(repr, METHODS))}; found {value!r}{hint}", name)
    return value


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
