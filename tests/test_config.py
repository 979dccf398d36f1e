"""Config format: the shipped example, and one error message per kind of bad input."""


import numpy as np
import pytest

from _problems import ROOT
from admittance import ConfigError
from admittance.config import default_config_text, load_config, parse_config
from admittance.examples import paper


def test_shipped_example_is_the_embedded_default():
    assert (ROOT / "examples" / "paper.toml").read_text(encoding="utf-8") == default_config_text()


def test_shipped_example_equals_examples_paper():
    cfg = load_config(ROOT / "examples" / "paper.toml")
    ref = paper()
    for k, v in ref.plant.matrices().items():
        np.testing.assert_allclose(getattr(cfg.problem.plant, k), v, rtol=1e-14, atol=1e-14)
    for k, v in ref.desired.matrices().items():
        np.testing.assert_allclose(getattr(cfg.problem.desired, k), v, rtol=1e-14, atol=1e-14)
    assert cfg.problem.gamma == ref.gamma


def test_state_space_model():
    P = paper()
    rows = "\n".join(f"{k} = {np.asarray(v).tolist()}" for k, v in P.plant.matrices().items())
    text = f'[plant]\nmodel = "state-space"\n{rows}\n[desired]\nAd = {P.desired.Ad.tolist()}\nBd = {P.desired.Bd.tolist()}\n[robust]\ngamma = "optimal"\n'
    cfg = parse_config(text)
    np.testing.assert_allclose(cfg.problem.plant.A, P.plant.A, rtol=1e-15)
    assert cfg.problem.gamma == "optimal"


def _replace(old: str, new: str) -> str:
    text = default_config_text()
    assert old in text
    return text.replace(old, new)


@pytest.mark.parametrize(
    "text, key, match",
    [
        ("", None, "empty"),
        ("[plant\nmodel = 1", None, r"TOML syntax error.*line 1"),
        (_replace('model = "joint"', 'model = "jiont"'), "plant.model", r"did you mean 'joint'"),
        (_replace("inertia = 1.2", "inertai = 1.2"), "plant.inertai", r"unknown key plant.inertai; did you mean 'inertia'"),
        (_replace("[weights]", "[weight]"), "weight", r"unknown section \[weight\].*did you mean 'weights'"),
        (_replace("inertia = 1.2 ", "# inertia = 1.2 "), "plant.inertia", "missing key plant.inertia"),
        (_replace("inertia = 1.2", 'inertia = "heavy"'), "plant.inertia", "plant.inertia must be a number; found str"),
        (_replace("inertia = 1.2", "inertia = nan"), "plant.inertia", "plant.inertia must be finite"),
        (_replace("damping = 7.232", "damping = inf"), "plant.damping", "plant.damping must be finite"),
        (_replace("inertia = 1.2", "inertia = 0.0"), "plant.inertia", "plant.inertia must be positive"),
        (_replace("inertia = 1.2", "inertia = -1.2"), "plant.inertia", "plant.inertia must be positive"),
        (_replace("noise = 0.01", "noise = 0"), "plant.noise", "plant.noise must be positive"),
        (_replace("gamma = 11.0", 'gamma = "big"'), "robust.gamma", "robust.gamma must be a positive number or \"optimal\""),
        (_replace("gamma = 11.0", "gamma = -3"), "robust.gamma", "robust.gamma must be a positive"),
        (_replace("gamma = 11.0", "gamma = true"), "robust.gamma", "robust.gamma must be a number"),
        (_replace("position = 1000.0", "position = -1.0"), "weights.position", "weights.position must be positive"),
    ],
)
def test_bad_config_names_the_key(text, key, match):
    with pytest.raises(ConfigError, match=match) as info:
        parse_config(text)
    assert info.value.key == key


def test_state_space_shape_error_names_matrix():
    P = paper()
    mats = {k: np.asarray(v).tolist() for k, v in P.plant.matrices().items()}
    mats["B3"] = [[0.0, 1.0], [1.0, 0.0]]
    rows = "\n".join(f"{k} = {v}" for k, v in mats.items())
    text = f'[plant]\nmodel = "state-space"\n{rows}\n[desired]\nAd = {P.desired.Ad.tolist()}\nBd = {P.desired.Bd.tolist()}\n'
    with pytest.raises(ConfigError, match=r"D13 has the wrong shape: expected \(3, 2\) but found \(3, 1\)"):
        parse_config(text)


def test_ragged_matrix():
    text = '[plant]\nmodel = "state-space"\nA = [[1.0, 2.0], [3.0]]\n'
    with pytest.raises(ConfigError, match="plant.A has rows of different lengths"):
        parse_config(text)


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "nope.toml")
    junk = tmp_path / "junk.toml"
    junk.write_bytes(bytes(range(256)))
    with pytest.raises(ConfigError, match="not a UTF-8 text file"):
        load_config(junk)
    with pytest.raises(ConfigError, match="is a directory"):
        load_config(tmp_path)
