"""One passivity verdict rule for every report (issue 12, item 3): a bare "passive" only for a margin >= 0.

A negative margin that the exact test accepts is reported as "passive within tolerance T", ``T`` the
rounding level of the computation (:attr:`admittance.analysis.PassivityResult.tolerance`), in the
continuous-time result, the sampled-data result, the CLI table and the JSON.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from admittance import design
from admittance.analysis import passivity, passivity_verdict

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _problems import random_robot  # noqa: E402


def _first_order(d):
    return ([[-1.0]], [[1.0]], [[1.0]], [[d]])


def test_verdict_rule():
    assert passivity_verdict(True, 0.0, 0.0) == "passive"
    assert passivity_verdict(True, 1e-3, 0.0) == "passive"
    assert passivity_verdict(True, -3e-11, 1e-10) == "passive within tolerance 1e-10"
    assert passivity_verdict(False, -1.0, 1e-10) == "not passive"


def test_negative_margin_within_rounding_is_not_a_bare_passive():
    # 1/(s + 1) + d: lambda_min(G + G^H) = 2 d, attained at infinity.
    r = passivity(_first_order(-1e-14))
    assert r.passive and r.margin < 0
    assert r.verdict.startswith("passive within tolerance ")
    assert -r.margin <= r.tolerance < 1e-8
    assert passivity(_first_order(0.0)).verdict == "passive"
    assert passivity(_first_order(0.5)).verdict == "passive" and passivity(_first_order(0.5)).tolerance == 0.0
    bad = passivity(_first_order(-1e-3))
    assert not bad.passive and bad.verdict == "not passive"


def test_tolerance_is_the_rounding_level_at_dc():
    # A velocity admittance s / (m s^2 + b s + k) in badly scaled coordinates: T(0) = 0 is computed to
    # rounding, and the tolerance must cover what the test finds there.
    rng = np.random.default_rng(3)
    A = np.array([[0.0, 1.0], [-8.0, -3.0]])
    S = rng.standard_normal((2, 2)) * 1e3 + np.eye(2)
    Si = np.linalg.inv(S)
    r = passivity((S @ A @ Si, S @ [[0.0], [1.0]], np.array([[0.0, 1.0]]) @ Si, [[0.0]]))
    assert r.passive
    assert r.margin >= 0 or -r.margin <= r.tolerance
    assert math.isfinite(r.tolerance)


# Found by scanning tests/test_properties.py random_robot seeds (issue 12 item 3): the design report said
# "passive, margin -2.45e-13" for the 2-joint unstable robot of seed 0.
@pytest.mark.slow
def test_design_report_on_a_random_robot_states_the_tolerance():
    problem = random_robot(0, 2, True)
    d = design(problem, gamma="optimal", gamma_margin=0.05)
    pas = d.admittance_passivity
    assert pas.passive
    if pas.margin < 0:
        assert pas.verdict == f"passive within tolerance {pas.tolerance:.2g}"
        assert -pas.margin <= pas.tolerance
    else:
        assert pas.verdict == "passive"
    adm = json.loads(json.dumps(d.to_dict(), default=float))["admittance"]
    assert adm["verdict"] == pas.verdict and adm["tolerance"] == pytest.approx(pas.tolerance)


@pytest.mark.slow
def test_cli_table_prints_the_verdict(capsys):
    from admittance.cli import main

    assert main(["design"]) == 0
    out = capsys.readouterr().out
    assert "passive, margin 0 at" in out  # the paper example: margin exactly 0, a bare "passive"


# Issue 12 item 3: "passive (margin -7.08e-14)" for the sampled-data loop of the paper example.
def test_sampled_data_report_uses_the_same_rule():
    from admittance.examples import paper
    from admittance.sampled import sampled_passivity

    p = paper()
    d = design(p)
    s = sampled_passivity(p, d.sampled_controller(1000.0), 1000.0)
    assert s.stable and s.passive
    if s.margin < 0:
        assert s.verdict == f"passive within tolerance {s.tolerance:.2g}" and -s.margin <= s.tolerance
    else:
        assert s.verdict == "passive"
    ff = d.feedforward
    assert ff.passivity_verdict == ("passive" if ff.passivity_margin >= 0 else
                                    f"passive within tolerance {ff.passivity_tolerance:.2g}")
