"""The declared operating envelope: the optional ``[environment]``, ``[uncertainty]`` and ``[deployment]`` tables.

Each table is optional; without any of them the configuration has no envelope (``envelope = None``)
and everything works as before. The tables become the library's types
(:class:`~admittance.envelope.box.EnvironmentBox`, :class:`~admittance.envelope.declared.Uncertainty`,
:class:`~admittance.envelope.box.Deployment`, grouped in an
:class:`~admittance.envelope.declared.Envelope`), whose own checks are the rules; this module reads
the TOML types and names the key at fault::

    [environment]              # per interaction port, units as the port (kg, N·s/m, N/m or kg·m², N·m·s/rad, N·m/rad)
    mass = [0.0, 1.0]          # [low, high] on every port, or one per port: [[0.0, 1.0], [0.0, 2.0]]
    damping = [0.0, 5.0]       # absent: [0, 0]
    stiffness = [0.0, 1e3]

    [uncertainty]              # the sweep's parameters (admittance sweep), as ranges [low, high]
    payload = [-2.0, 2.0]      # [kg] at the tool (joint models: at the end of a planar arm of link lengths lever)
    lever = 0.3                # [m], one or one per joint (joint and joints models; needs payload)
    inertia_scale = [0.9, 1.1]
    damping_scale = [0.5, 1.5]
    stiffness_scale = [0.8, 1.2]   # joint and joints models
    pose = [-0.1, 0.1]         # model = "urdf": offsets [rad] from plant.pose, one range or one per joint

    [deployment]
    rate = 1000.0              # [Hz]
    delay_samples = 0          # 0 or 1 sample between the measurement and the new u
    filter_cutoff = 200.0      # optional force-sensor low-pass [Hz] (below rate / 2); absent: none
    filter_order = 2           # its order (Butterworth), with filter_cutoff
    hold = "zoh"               # the hold on u (the only one modelled)
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from ..envelope.box import Deployment, EnvironmentBox, Range
from ..envelope.declared import Envelope, Uncertainty
from ..exceptions import ConfigError
from ..parameters import UNCERTAIN_PARAMETERS
from ..problem import AdmittanceProblem
from .keys import ENVELOPE_KEYS, ENVIRONMENT_KEYS
from .values import integer, keyed, number, numbers

__all__ = ["envelope_from_tables"]


def _ranges(key: str, value: Any) -> tuple[list[Range], bool]:
    """``[low, high]`` (one range, ``True``) or ``[[low, high], ...]`` (one per port or joint, ``False``)."""
    if isinstance(value, list) and len(value) == 2 and not any(isinstance(v, list) for v in value):
        return [(number(f"{key}[0]", value[0]), number(f"{key}[1]", value[1]))], True
    if isinstance(value, list) and value and all(isinstance(r, list) and len(r) == 2 for r in value):
        return [(number(f"{key}[{i}][0]", r[0]), number(f"{key}[{i}][1]", r[1])) for i, r in enumerate(value)], False
    raise ConfigError(f"{key} must be a range [low, high], or one per port or joint [[low, high], ...]; "
                      f"found {value!r}", key)


def _pair(key: str, value: Any) -> Range:
    rs, single = _ranges(key, value)
    if not single:
        raise ConfigError(f"{key} must be one range [low, high]; found {value!r}", key)
    return rs[0]


def _environment(body: dict[str, Any], ports: int) -> EnvironmentBox:
    zero = ((0.0, 0.0),) * ports
    ranges: dict[str, tuple[Range, ...]] = {}
    for key in sorted(ENVIRONMENT_KEYS):
        name = f"environment.{key}"
        if key not in body:
            ranges[key] = zero
            continue
        rs, single = _ranges(name, body[key])
        if single:
            rs = rs * ports
        elif len(rs) != ports:
            raise ConfigError(f"{name} has {len(rs)} ranges; the problem has {ports} interaction port(s): give one "
                              "range [low, high] for every port, or one per port", name)
        with keyed(name, "environment."):  # the box's rule (0 <= low <= high), on this key alone
            EnvironmentBox(**{k: tuple(rs) if k == key else zero for k in ENVIRONMENT_KEYS})
        ranges[key] = tuple(rs)
    with keyed("environment", "environment: "):
        return EnvironmentBox(**ranges)


def _uncertainty(body: dict[str, Any], data: dict[str, Any], problem: AdmittanceProblem, model: str) -> Uncertainty:
    for key in body:
        if model == "state-space":
            raise ConfigError(f"uncertainty.{key} does not apply to a state-space model: it has no mechanics to "
                              "perturb (declare the uncertainty of a joint, joints or urdf model)", f"uncertainty.{key}")
        if model == "urdf" and key in ("lever", "stiffness_scale"):
            why = ("the payload hangs at the URDF's frame" if key == "lever" else
                   "its stiffness is the gravity stiffness of its links (use payload and inertia_scale)")
            raise ConfigError(f"uncertainty.{key} does not apply to a URDF model: {why}", f"uncertainty.{key}")
        if model != "urdf" and key == "pose":
            raise ConfigError("uncertainty.pose (a box of poses around plant.pose) needs a URDF model "
                              '(model = "urdf"); a joint model is linear about one pose', "uncertainty.pose")
    if "lever" in body and "payload" not in body:
        raise ConfigError("uncertainty.lever places a payload: give uncertainty.payload too", "uncertainty.lever")
    kwargs: dict[str, Any] = {}
    for key in UNCERTAIN_PARAMETERS:
        if key in body:
            name = f"uncertainty.{key}"
            kwargs[key] = _pair(name, body[key])
            with keyed(name, "uncertainty."):
                Uncertainty(**{key: kwargs[key]})
    if "lever" in body:
        raw = numbers("uncertainty.lever", body["lever"])
        if isinstance(raw, list) and any(isinstance(v, list) for v in raw):
            raise ConfigError(f"uncertainty.lever must be a number or one per joint; found {body['lever']!r}",
                              "uncertainty.lever")
        lever = raw if isinstance(raw, list) else [raw]
        joints = problem.plant.m
        if len(lever) not in (1, joints):
            raise ConfigError(f"uncertainty.lever has {len(lever)} entries; the model has {joints} joints "
                              f"(give 1 or {joints})", "uncertainty.lever")
        with keyed("uncertainty.lever", "uncertainty."):
            Uncertainty(lever=raw)  # type: ignore[arg-type]
        kwargs["lever"] = tuple(lever)
    if "pose" in body:
        rs, _ = _ranges("uncertainty.pose", body["pose"])
        q0 = numbers("plant.pose", data["plant"]["pose"])
        joints = len(q0) if isinstance(q0, list) else 1
        if len(rs) not in (1, joints):
            raise ConfigError(f"uncertainty.pose has {len(rs)} ranges; plant.pose has {joints} joints "
                              f"(give one range for every joint, or {joints})", "uncertainty.pose")
        kwargs["pose"] = tuple(rs)
        with keyed("uncertainty.pose", "uncertainty."):
            Uncertainty(pose=kwargs["pose"])
    with keyed("uncertainty", "uncertainty: "):
        return Uncertainty(**kwargs)


def _deployment(body: dict[str, Any]) -> Deployment:
    if "rate" not in body:
        raise ConfigError("missing key deployment.rate (the controller's sampling rate [Hz])", "deployment.rate")
    with keyed("deployment.rate", "deployment."):
        deployment = Deployment(number("deployment.rate", body["rate"]))
    if "filter_order" in body and "filter_cutoff" not in body:
        raise ConfigError("deployment.filter_order is the order of the force-sensor low-pass: give "
                          "deployment.filter_cutoff too (or drop the order: no filter)", "deployment.filter_order")
    for key in ("delay_samples", "filter_cutoff", "filter_order", "hold"):
        if key not in body:
            continue
        name, raw = f"deployment.{key}", body[key]
        if key == "hold" and not isinstance(raw, str):
            raise ConfigError(f'deployment.hold must be a name ("zoh"); found {raw!r}', name)
        value: Any = number(name, raw) if key == "filter_cutoff" else raw if key == "hold" else integer(name, raw)
        changes: dict[str, Any] = {key: value}
        with keyed(name, "deployment."):  # the deployment's own rule for this key
            deployment = replace(deployment, **changes)
    return deployment  # the cut-off below Nyquist: Deployment's own rule


def envelope_from_tables(data: dict[str, Any], problem: AdmittanceProblem, model: str) -> Envelope | None:
    """The declared operating envelope of a configuration, or ``None`` without any of its tables.

    Parameters
    ----------
    data
        The parsed TOML document (sections and keys already checked against the table of keys).
    problem
        The problem it describes (its interaction ports and joints).
    model
        Its ``plant.model``.

    Returns
    -------
    Envelope or None
        ``None`` when none of ``[environment]``, ``[uncertainty]``, ``[deployment]`` is given;
        else an envelope with ``None`` for each table not given.

    Raises
    ------
    ConfigError
        A bad value, naming the key (``environment.mass``, ``deployment.delay_samples``, ...).
    """
    if not any(table in data for table in ENVELOPE_KEYS):
        return None
    environment = _environment(data["environment"], problem.plant.q2) if "environment" in data else None
    body = dict(data.get("uncertainty", {}))
    index = 0.0
    if "passivity_index" in body:  # the margin every plant keeps, not a range of the plant: the Envelope's own
        index = number("uncertainty.passivity_index", body.pop("passivity_index"))
        if index < 0:
            raise ConfigError("uncertainty.passivity_index is the least damping the port renders (output-strict "
                              f"passivity index) and must be >= 0; found {index!r}", "uncertainty.passivity_index")
    align = False
    if "align_stiffness" in body:  # how the cell's feedback is built, not a range of the plant: the Envelope's own
        align = body.pop("align_stiffness")
        if not isinstance(align, bool):
            raise ConfigError(f"uncertainty.align_stiffness must be true or false; found {align!r}",
                              "uncertainty.align_stiffness")
        if align:
            from ..envelope.alignment import check_alignable
            from ..exceptions import InvalidInputError

            try:
                check_alignable(problem)
            except InvalidInputError as exc:
                raise ConfigError(f"uncertainty.align_stiffness: {exc}", "uncertainty.align_stiffness") from exc
    uncertainty = _uncertainty(body, data, problem, model) if body else None
    deployment = _deployment(data["deployment"]) if "deployment" in data else None
    return Envelope(environment=environment, uncertainty=uncertainty, deployment=deployment, passivity_index=index,
                    align_stiffness=align)
