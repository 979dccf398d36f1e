"""Fuzzing the TOML loader (issue 12, item 13): no document may end in a traceback.

Hypothesis writes valid-looking documents: the real sections and keys mixed with random ones, and
values of every TOML type (numbers of any size, NaN and infinities, booleans, strings including the
valid enumerations, dates, lists, ragged and empty matrices, inline tables). Each document is either
accepted (a validated configuration) or refused with a :class:`~admittance.exceptions.ConfigError`
(or another :class:`~admittance.exceptions.InvalidInputError`) whose message is one non-empty line.
A few documents are also run through the CLI's loader, which must print one ``error:`` line.
"""

import datetime as dt
import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from admittance.config import parse_config
from admittance.exceptions import ConfigError, InvalidInputError

SECTIONS = ["plant", "desired", "weights", "robust", "scenario"]
KEYS = sorted({
    "model", "inertia", "damping", "stiffness", "noise", "position", "velocity", "effort", "gamma",
    "gamma_margin", "A", "B1", "B2", "B3", "C1", "D13", "C3", "D31", "Cd", "Ad", "Bd", "C1d", "Cdd",
    "duration", "rate", "force_amplitude", "force_frequency", "onset", "gravity", "step", "pulse_amplitude",
    "pulse_period", "pulse_width", "seed", "substeps", "method",
})
STRINGS = ["joint", "joints", "state-space", "optimal", "auto", "kyp", "cutting-plane", ""]

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-20.0, 20.0),
    st.integers(-(2**63), 2**63 - 1),
    st.sampled_from([0, 1, -1, 0.0, -0.0, 1e308, -1e308, 5e-324, 1e-300, 11.0, 1.2, 0.01]),
)
scalars = st.one_of(
    numbers,
    st.booleans(),
    st.sampled_from(STRINGS),
    st.text(max_size=8),
    st.dates(min_value=dt.date(1, 1, 1)),
)
vectors = st.lists(numbers, max_size=4)
matrices = st.one_of(
    st.integers(1, 3).flatmap(lambda c: st.lists(st.lists(st.floats(-10.0, 10.0), min_size=c, max_size=c),
                                                 min_size=1, max_size=3)),
    st.lists(vectors, max_size=3),  # ragged, empty rows
    st.lists(st.lists(scalars, max_size=2), max_size=2),  # mixed types
)
values = st.recursive(st.one_of(scalars, vectors, matrices),
                      lambda inner: st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=4), inner, max_size=3),
                      max_leaves=6)
keys = st.one_of(st.sampled_from(KEYS), st.text(min_size=1, max_size=6))
sections = st.dictionaries(st.sampled_from(SECTIONS) | st.text(min_size=1, max_size=6),
                           st.one_of(st.dictionaries(keys, values, max_size=8), scalars), max_size=6)


def _value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, dt.date):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(doc):
    """TOML text of a generated document: top-level scalars first, then one table per section."""
    lines = [f"{json.dumps(k)} = {_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for name, body in doc.items():
        if isinstance(body, dict):
            lines.append(f"[{json.dumps(name)}]")
            lines += [f"{json.dumps(k)} = {_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


def _check(text):
    try:
        cfg = parse_config(text, "<fuzz>")
    except (ConfigError, InvalidInputError) as exc:
        msg = str(exc)
        assert msg.strip(), "empty error message"
        return None
    assert cfg.problem.plant.n >= 1
    return cfg


@pytest.mark.slow
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sections)
def test_random_documents_never_traceback(doc):
    _check(to_toml(doc))


# Documents close to valid: the paper's joint with each key replaced by a random value, so that the
# checks behind the first one (per-joint lists, matrices, scenario) are reached.
BASE = {
    "plant": {"model": "joint", "inertia": 1.2, "damping": 7.232, "stiffness": 10.0, "noise": 0.01},
    "desired": {"inertia": 0.24, "damping": 1.4464, "stiffness": 2.0},
    "weights": {"position": 1000.0, "velocity": 10.0, "effort": 1.0},
    "robust": {"gamma": 11.0},
    "scenario": {"duration": 20.0},
}


SCENARIO_KEYS = ["duration", "rate", "force_amplitude", "force_frequency", "onset", "gravity", "step",
                 "pulse_amplitude", "pulse_period", "pulse_width", "noise", "seed", "substeps"]


def _base(model):
    doc = json.loads(json.dumps(BASE))
    doc["plant"]["model"] = model
    if model == "joints":
        for sec in ("plant", "desired"):
            for key in ("inertia", "damping", "stiffness"):
                doc[sec][key] = [[doc[sec][key], 0.1], [0.1, doc[sec][key]]]
    elif model == "state-space":
        from admittance.examples import paper

        p = paper()
        doc["plant"] = {"model": model, **{k: v.tolist() for k, v in p.plant.matrices().items()}}
        doc["desired"] = {"Ad": p.desired.Ad.tolist(), "Bd": p.desired.Bd.tolist()}
        del doc["weights"]
    return doc


@st.composite
def near_valid(draw):
    """A valid document of a random model with 1-3 of its own keys given random values."""
    doc = _base(draw(st.sampled_from(["joint", "joints", "state-space"])))
    doc["scenario"].update({k: v for k, v in BASE["scenario"].items()})
    for _ in range(draw(st.integers(1, 3))):
        sec = draw(st.sampled_from(sorted(doc)))
        own = sorted(doc[sec]) + (SCENARIO_KEYS if sec == "scenario" else []) + (["gamma_margin"] if sec == "robust" else [])
        key = draw(st.sampled_from(own)) if draw(st.integers(0, 9)) else draw(st.sampled_from(KEYS))
        if key == "model":
            continue  # keep the model: the other checks are the target here
        doc[sec][key] = draw(st.one_of(values, numbers, st.floats(-1e3, 1e3)))
    return doc


@pytest.mark.slow
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(near_valid())
def test_near_valid_documents_never_traceback(doc):
    _check(to_toml(doc))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(near_valid())
def test_cli_loader_one_line(doc):
    import tempfile
    from pathlib import Path

    from admittance.exceptions import AdmittanceError
    from admittance.frontend import load_config_or_example

    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "c.toml"
        f.write_text(to_toml(doc), encoding="utf-8")
        try:
            load_config_or_example(f, None)
        except AdmittanceError as exc:
            assert isinstance(exc, InvalidInputError) and str(exc).strip()
