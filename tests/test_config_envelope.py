"""The declared operating envelope in the config (issue #23, item 1): ``[environment]``, ``[uncertainty]``,
``[deployment]``, parsed into the envelope types, every bad value refused naming its key, and nothing
changed without them."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from admittance.config import default_config_text, load_config, parse_config
from admittance.config.keys import UNCERTAINTY_KEYS
from admittance.envelope import Deployment, Envelope, EnvironmentBox, Uncertainty
from admittance.exceptions import ConfigError, InvalidInputError
from admittance.parameters import PARAMETERS, UNCERTAIN_PARAMETERS
from admittance.sweep.cases import check_parameter, grid_cases

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
PAPER = default_config_text()
TWO_LINK = (EXAMPLES / "two_link.toml").read_text(encoding="utf-8")


def _has_pinocchio() -> bool:
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        return False
    return True


def _has_panda() -> bool:
    if not _has_pinocchio():
        return False
    from admittance.robots import robot_urdf

    try:
        robot_urdf("panda")
    except Exception:
        return False
    return True


needs_pinocchio = pytest.mark.skipif(not _has_pinocchio(), reason="the robots extra (pinocchio) is not installed")
PLANAR = ('[plant]\nmodel = "urdf"\nrobot = "planar_arm"\npose = [0.3, 0.8, -0.5]\nframe = "tool"\naxes = ["x", "z"]\n'
          "[desired]\ninertia = 1.5\ndamping = 15.0\nstiffness = 100.0\n")


def _toml(tables: dict) -> str:
    """TOML text of tables of numbers, strings and lists (JSON writes those as TOML does)."""
    return "".join(f"\n[{name}]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in body.items())
                   for name, body in tables.items())


def _config_fields_but_envelope(cfg):
    return {f.name: getattr(cfg, f.name) for f in fields(cfg) if f.name not in ("envelope", "source", "problem")}


# --- the shipped examples ------------------------------------------------------------------------------------

def test_paper_envelope_example_parses_into_the_envelope_types():
    cfg = load_config(EXAMPLES / "paper_envelope.toml")
    env = cfg.envelope
    assert isinstance(env, Envelope)
    assert env.deployment == Deployment(1000.0, delay_samples=0)
    assert env.environment == EnvironmentBox(mass=(0.0, 1.0), damping=(0.0, 5.0), stiffness=(0.0, 1e3))
    assert env.uncertainty == Uncertainty(payload=(-2.0, 2.0), lever=0.3, damping_scale=(0.5, 1.5))
    assert env.uncertainty.lever == (0.3,) and env.uncertainty.inertia_scale is None


def test_the_envelope_changes_nothing_else():
    # Absent tables are today's behaviour; present ones add the envelope and nothing more.
    plain, enveloped = load_config(EXAMPLES / "paper.toml"), load_config(EXAMPLES / "paper_envelope.toml")
    assert plain.envelope is None
    for name, mat in plain.problem.plant.matrices().items():
        np.testing.assert_array_equal(getattr(enveloped.problem.plant, name), mat)
    np.testing.assert_array_equal(enveloped.problem.desired.Ad, plain.problem.desired.Ad)
    assert enveloped.problem.gamma == plain.problem.gamma
    assert _config_fields_but_envelope(enveloped) == _config_fields_but_envelope(plain)


@needs_pinocchio
@pytest.mark.skipif(not _has_panda(), reason="example-robot-data (the Panda's URDF) is not installed")
def test_panda_envelope_example_loads():
    cfg = load_config(EXAMPLES / "panda_envelope.toml")
    env = cfg.envelope
    assert env.deployment == Deployment(1000.0, delay_samples=1)
    assert env.environment == EnvironmentBox.uniform(3, mass=(0.0, 2.0), stiffness=(0.0, 3e3))
    assert env.uncertainty == Uncertainty(pose=(-0.1, 0.1))
    pose = cfg.problem.metadata["urdf_build"]["pose"]
    box = env.uncertainty.ranges(pose)
    assert sorted(box) == [f"q{i}" for i in range(1, 8)]
    for i, q in enumerate(pose):
        assert box[f"q{i + 1}"] == pytest.approx((q - 0.1, q + 0.1), abs=1e-15)
    plain = load_config(EXAMPLES / "panda_cartesian.toml")
    assert plain.envelope is None
    for name, mat in plain.problem.plant.matrices().items():
        np.testing.assert_array_equal(getattr(cfg.problem.plant, name), mat)


def test_every_shipped_example_without_envelope_tables_has_none():
    for path in sorted(EXAMPLES.glob("*.toml")):
        text = path.read_text(encoding="utf-8")
        declares = any(line.startswith(("[environment]", "[uncertainty]", "[deployment]")) for line in text.splitlines())
        assert declares == path.name.endswith("_envelope.toml"), path.name
    assert "# [environment]" in PAPER and parse_config(PAPER).envelope is None  # documented, commented out
    uncommented = "\n".join(line[2:] if line.startswith("# ") and "=" in line or line.startswith("# [") else line
                            for line in PAPER.splitlines())
    assert parse_config(uncommented).envelope == Envelope(
        environment=EnvironmentBox(mass=(0.0, 1.0), damping=(0.0, 5.0), stiffness=(0.0, 1e3)),
        uncertainty=Uncertainty(payload=(-2.0, 2.0), lever=0.3, damping_scale=(0.5, 1.5)),
        deployment=Deployment(1000.0, 0, 200.0, 2, "zoh"))
    assert parse_config(TWO_LINK).envelope is None


# --- parsing -------------------------------------------------------------------------------------------------

def test_each_table_alone():
    env = parse_config(PAPER + "\n[deployment]\nrate = 500\n").envelope
    assert env == Envelope(deployment=Deployment(500.0))
    env = parse_config(PAPER + "\n[environment]\nstiffness = [10, 100]\n").envelope
    assert env == Envelope(environment=EnvironmentBox(mass=(0.0, 0.0), damping=(0.0, 0.0), stiffness=(10.0, 100.0)))
    env = parse_config(PAPER + "\n[uncertainty]\ninertia_scale = [0.9, 1.1]\nstiffness_scale = [0.5, 2]\n").envelope
    assert env == Envelope(uncertainty=Uncertainty(inertia_scale=(0.9, 1.1), stiffness_scale=(0.5, 2.0)))
    env = parse_config(PAPER + "\n[environment]\n").envelope  # an empty table: a declared, empty box
    assert env.environment == EnvironmentBox.uniform(1) and env.deployment is None and env.uncertainty is None


def test_a_range_applies_to_every_port_and_a_list_gives_one_per_port():
    cfg = parse_config(TWO_LINK + "\n[environment]\nmass = [0, 1]\nstiffness = [[0, 100], [0, 200]]\n")
    box = cfg.envelope.environment
    assert cfg.problem.plant.q2 == 2 and box.ports == 2
    assert box.mass == ((0.0, 1.0), (0.0, 1.0))
    assert box.stiffness == ((0.0, 100.0), (0.0, 200.0))
    assert box.damping == ((0.0, 0.0), (0.0, 0.0))


def test_deployment_keys():
    text = PAPER + '\n[deployment]\nrate = 2000\ndelay_samples = 1\nfilter_cutoff = 300.0\nfilter_order = 4\nhold = "zoh"\n'
    assert parse_config(text).envelope.deployment == Deployment(2000.0, 1, 300.0, 4, "zoh")


def test_lever_per_joint_on_a_joints_model():
    cfg = parse_config(TWO_LINK + "\n[uncertainty]\npayload = [0, 1]\nlever = [0.4, 0.3]\n")
    assert cfg.envelope.uncertainty.lever == (0.4, 0.3)


def test_uncertainty_names_are_the_sweeps():
    # One table of parameters: the [uncertainty] keys are the sweep's names, and its ranges are sweep cases.
    assert set(UNCERTAIN_PARAMETERS) <= set(PARAMETERS)
    # passivity_index is the margin every plant keeps and align_stiffness how their feedback is built (not ranges
    # of the plant): the Envelope's own.
    assert UNCERTAINTY_KEYS == {*UNCERTAIN_PARAMETERS, "lever", "pose", "passivity_index", "align_stiffness"}
    unc = load_config(EXAMPLES / "paper_envelope.toml").envelope.uncertainty
    ranges = unc.ranges()
    assert ranges == {"payload": (-2.0, 2.0), "damping_scale": (0.5, 1.5)}
    assert all(check_parameter(k, v) == v for k, r in ranges.items() for v in r)
    cases = grid_cases({k: list(r) for k, r in ranges.items()})
    assert len(cases) == 4 and sorted(map(sorted, (c.params.items() for c in cases.cases))) == sorted(
        map(sorted, (c.items() for c in unc.corners())))


@needs_pinocchio
def test_pose_box_on_a_urdf_model():
    cfg = parse_config(PLANAR + "\n[uncertainty]\npose = [[-0.1, 0.1], [0, 0.2], [-0.05, 0]]\npayload = [0, 1]\n"
                       "inertia_scale = [0.8, 1.2]\n")
    unc = cfg.envelope.uncertainty
    assert unc.pose == ((-0.1, 0.1), (0.0, 0.2), (-0.05, 0.0))
    box = unc.pose_box([0.3, 0.8, -0.5])
    np.testing.assert_allclose(box, [(0.2, 0.4), (0.8, 1.0), (-0.55, -0.5)], rtol=0, atol=1e-15)
    assert len(unc.corners([0.3, 0.8, -0.5])) == 2 ** 5


# --- round trip ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("tables", [
    {"deployment": {"rate": 1000.0, "delay_samples": 0}},
    {"deployment": {"rate": 4000.0, "delay_samples": 1, "filter_cutoff": 250.0, "filter_order": 3, "hold": "zoh"},
     "environment": {"mass": [0.0, 1.0], "damping": [0.0, 5.0], "stiffness": [0.0, 1e3]},
     "uncertainty": {"payload": [-2.0, 2.0], "lever": 0.3, "inertia_scale": [0.9, 1.1], "damping_scale": [0.5, 1.5],
                     "stiffness_scale": [-1.0, 1.0]}},
    {"uncertainty": {"damping_scale": [0.0, 0.0]}},
])
def test_round_trip_through_the_envelope_types(tables):
    env = parse_config(PAPER + _toml(tables)).envelope
    again = parse_config(PAPER + _toml(env.to_dict())).envelope
    assert again == env
    built = Envelope(
        environment=EnvironmentBox(**tables["environment"]) if "environment" in tables else None,
        uncertainty=Uncertainty(**tables["uncertainty"]) if "uncertainty" in tables else None,
        deployment=Deployment(**tables["deployment"]) if "deployment" in tables else None)
    assert built == env
    assert json.loads(json.dumps(env.to_dict())) == env.to_dict()


def test_envelope_refuses_the_wrong_types():
    with pytest.raises(InvalidInputError, match="deployment must be a Deployment or None"):
        Envelope(deployment=1000.0)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="payload is reversed"):
        Uncertainty(payload=(1.0, -1.0))


# --- every refusal names its key -----------------------------------------------------------------------------

@pytest.mark.parametrize("table, key, match", [
    # [environment]
    ("[environment]\nmass = [1.0, 0.0]", "environment.mass", r"environment.mass\[0\] must satisfy 0 <= low <= high"),
    ("[environment]\nmass = [-1.0, 1.0]", "environment.mass", r"environment.mass\[0\] must satisfy 0 <= low"),
    ("[environment]\ndamping = [0, -5]", "environment.damping", r"environment.damping\[0\]"),
    ("[environment]\nstiffness = [0, inf]", "environment.stiffness[1]", "environment.stiffness\\[1\\] must be finite"),
    ("[environment]\nmass = 1.0", "environment.mass", r"must be a range \[low, high\]"),
    ("[environment]\nmass = [0, 1, 2]", "environment.mass", r"must be a range \[low, high\]"),
    ("[environment]\nmass = [[0, 1], [0, 2]]", "environment.mass", "has 2 ranges; the problem has 1 interaction port"),
    ('[environment]\nmass = [0, "1"]', "environment.mass[1]", "environment.mass\\[1\\] must be a number; found str"),
    ("[environment]\nmas = [0, 1]", "environment.mas", "did you mean 'mass'"),
    # [uncertainty]
    ("[uncertainty]\npayload = [2.0, -2.0]", "uncertainty.payload", "uncertainty.payload is reversed"),
    ("[uncertainty]\ninertia_scale = [0.0, 1.0]", "uncertainty.inertia_scale", "uncertainty.inertia_scale must be positive"),
    ("[uncertainty]\ndamping_scale = [-0.5, 1.0]", "uncertainty.damping_scale", "uncertainty.damping_scale must be >= 0"),
    ("[uncertainty]\npayload = 2.0", "uncertainty.payload", r"must be a range \[low, high\]"),
    ("[uncertainty]\npayload = [[0, 1]]", "uncertainty.payload", r"must be one range \[low, high\]"),
    ("[uncertainty]\npayload = [0, 1]\nlever = -0.3", "uncertainty.lever", "uncertainty.lever must be positive"),
    ("[uncertainty]\npayload = [0, 1]\nlever = [0.3, 0.2]", "uncertainty.lever", "has 2 entries; the model has 1 joints"),
    ("[uncertainty]\nlever = 0.3", "uncertainty.lever", "give uncertainty.payload too"),
    ("[uncertainty]\npose = [-0.1, 0.1]", "uncertainty.pose", r"needs a URDF model"),
    ("[uncertainty]\npaylod = [0, 1]", "uncertainty.paylod", "did you mean 'payload'"),
    # [deployment]
    ("[deployment]\ndelay_samples = 0", "deployment.rate", "missing key deployment.rate"),
    ("[deployment]\nrate = -1000", "deployment.rate", "deployment.rate must be a positive number of Hz"),
    ("[deployment]\nrate = 0", "deployment.rate", "deployment.rate must be a positive number of Hz"),
    ('[deployment]\nrate = "1 kHz"', "deployment.rate", "deployment.rate must be a number; found str"),
    ("[deployment]\nrate = 1000\ndelay_samples = 2", "deployment.delay_samples", "deployment.delay_samples must be 0 or 1"),
    ("[deployment]\nrate = 1000\ndelay_samples = 0.5", "deployment.delay_samples", "must be an integer"),
    ("[deployment]\nrate = 1000\ndelay_samples = true", "deployment.delay_samples", "must be an integer"),
    ("[deployment]\nrate = 1000\nfilter_cutoff = 500", "deployment.filter_cutoff", "at or above the Nyquist frequency 500 Hz"),
    ("[deployment]\nrate = 1000\nfilter_cutoff = 2000", "deployment.filter_cutoff", "Nyquist"),
    ("[deployment]\nrate = 1000\nfilter_cutoff = -10", "deployment.filter_cutoff", "deployment.filter_cutoff must be a positive"),
    ("[deployment]\nrate = 1000\nfilter_cutoff = 100\nfilter_order = 9", "deployment.filter_order",
     "deployment.filter_order must be an integer from 1 to 8"),
    ("[deployment]\nrate = 1000\nfilter_order = 2", "deployment.filter_order", "give deployment.filter_cutoff too"),
    ('[deployment]\nrate = 1000\nhold = "foh"', "deployment.hold", r"deployment.hold must be one of \('zoh',\)"),
    ("[deployment]\nrate = 1000\nhold = 0", "deployment.hold", "deployment.hold must be a name"),
    ("[deployment]\nrat = 1000", "deployment.rat", "did you mean 'rate'"),
])
def test_bad_envelope_names_the_key(table, key, match):
    with pytest.raises(ConfigError, match=match) as info:
        parse_config(PAPER + "\n" + table + "\n")
    assert info.value.key == key
    assert len(str(info.value).splitlines()) == 1


def test_uncertainty_of_a_state_space_model_is_refused():
    from admittance.examples import paper

    P = paper()
    rows = "\n".join(f"{k} = {np.asarray(v).tolist()}" for k, v in P.plant.matrices().items())
    text = f'[plant]\nmodel = "state-space"\n{rows}\n[desired]\nAd = {P.desired.Ad.tolist()}\nBd = {P.desired.Bd.tolist()}\n'
    cfg = parse_config(text + "[environment]\nmass = [0, 1]\n[deployment]\nrate = 1000\n")  # these apply
    assert cfg.envelope.environment.mass == ((0.0, 1.0),)
    with pytest.raises(ConfigError, match="does not apply to a state-space model") as info:
        parse_config(text + "[uncertainty]\npayload = [0, 1]\n")
    assert info.value.key == "uncertainty.payload"


@needs_pinocchio
@pytest.mark.parametrize("table, key, match", [
    ("[uncertainty]\npayload = [0, 1]\nlever = 0.3", "uncertainty.lever", "hangs at the URDF's frame"),
    ("[uncertainty]\nstiffness_scale = [0.5, 1.5]", "uncertainty.stiffness_scale", "gravity stiffness of its links"),
    ("[uncertainty]\npose = [[-0.1, 0.1], [-0.1, 0.1]]", "uncertainty.pose", "has 2 ranges; plant.pose has 3 joints"),
    ("[uncertainty]\npose = [0.1, -0.1]", "uncertainty.pose", r"uncertainty.pose\[0\] is reversed"),
    ("[uncertainty]\npose = [0, nan]", "uncertainty.pose[1]", "must be finite"),
    ("[environment]\nmass = [[0, 1], [0, 1], [0, 1]]", "environment.mass", "the problem has 2 interaction port"),
])
def test_bad_robot_envelope_names_the_key(table, key, match):
    with pytest.raises(ConfigError, match=match) as info:
        parse_config(PLANAR + table + "\n")
    assert info.value.key == key


# --- no document ends in a traceback -------------------------------------------------------------------------

_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-3, 3), st.booleans(), st.sampled_from(["zoh", "x", ""]),
    st.lists(st.one_of(st.floats(-1e4, 1e4), st.integers(-2, 2)), max_size=3),
    st.lists(st.lists(st.floats(-10.0, 10.0), min_size=2, max_size=2), max_size=3),
)
_tables = st.fixed_dictionaries({}, optional={
    "environment": st.dictionaries(st.sampled_from(["mass", "damping", "stiffness"]), _values, max_size=3),
    "uncertainty": st.dictionaries(st.sampled_from(sorted(UNCERTAINTY_KEYS)), _values, max_size=3),
    "deployment": st.dictionaries(st.sampled_from(["rate", "delay_samples", "filter_cutoff", "filter_order", "hold"]),
                                  _values, max_size=4),
})


def _value_toml(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v > 0 else "-inf") if v in (float("inf"), float("-inf")) else repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value_toml(x) for x in v) + "]"
    return json.dumps(v)


@settings(max_examples=150, deadline=None)
@given(_tables)
def test_random_envelope_tables_never_traceback(tables):
    text = PAPER + "".join(f"\n[{name}]\n" + "".join(f"{k} = {_value_toml(v)}\n" for k, v in body.items())
                           for name, body in tables.items())
    try:
        cfg = parse_config(text)
    except ConfigError as exc:
        assert str(exc).strip() and len(str(exc).splitlines()) == 1 and exc.key
        return
    assert (cfg.envelope is None) == (not tables)


def test_the_passivity_index_is_declared_with_the_uncertainty_and_bad_values_are_refused():
    cfg = parse_config(PAPER + "\n[uncertainty]\ndamping_scale = [0.5, 1.5]\npassivity_index = 1.5\n")
    env = cfg.envelope
    assert env.passivity_index == 1.5 and env.uncertainty.ranges() == {"damping_scale": (0.5, 1.5)}
    assert env.to_dict()["uncertainty"]["passivity_index"] == 1.5
    alone = parse_config(PAPER + "\n[uncertainty]\npassivity_index = 2\n").envelope
    assert alone.uncertainty is None and alone.passivity_index == 2.0
    assert parse_config(PAPER + "\n[uncertainty]\ndamping_scale = [0.5, 1.5]\n").envelope.passivity_index == 0.0
    for bad in ("-1.0", '"high"', "nan", "[1, 2]"):
        with pytest.raises(ConfigError, match="uncertainty.passivity_index"):
            parse_config(PAPER + f"\n[uncertainty]\npassivity_index = {bad}\n")
    with pytest.raises(InvalidInputError, match="passivity_index"):
        Envelope(passivity_index=-0.5)


def test_align_stiffness_is_a_flag_of_the_envelope():
    cfg = parse_config(TWO_LINK + "\n[uncertainty]\nalign_stiffness = true\n")
    assert cfg.envelope.align_stiffness and cfg.envelope.uncertainty is None
    assert cfg.envelope.to_dict()["uncertainty"] == {"align_stiffness": True}
    assert not parse_config(TWO_LINK + "\n[uncertainty]\npassivity_index = 1.0\n").envelope.align_stiffness
    with pytest.raises(ConfigError, match="uncertainty.align_stiffness must be true or false"):
        parse_config(TWO_LINK + "\n[uncertainty]\nalign_stiffness = 1\n")
