"""A gain schedule designed with an envelope (issue #23): each case for its grid cell, and the pieces that make it run.

* :func:`~admittance.feedforward.vertices.sampled_vertex_program` (frequency cuts) against the KYP program
  :func:`~admittance.feedforward.vertices.vertex_program` on the paper joint's vertex plants: two formulations of
  the same program, compared on the exact ``||T_z1w2||_inf`` of their gains and on the exact passivity of every
  plant (hand-built loop);
* the member rule for a margin negative only at rounding level (``T_z2w2(0) = 0``) with a positive output index;
* :func:`~admittance.sweep.schedule.cell_ranges` / :func:`~admittance.sweep.schedule.cell_plants`;
* ``admittance sweep --mode design --envelope``: on a schedule of the paper joint whose nominal designs fail
  neighbour checks, every envelope design is passive at every neighbour (the sweep's own cross-check,
  built independently of the design: :func:`admittance.sweep.schedule.cross_check`).
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from admittance.controller import assemble_controller
from admittance.envelope import Deployment, EnvironmentBox, ParameterBox, design_for_envelope
from admittance.envelope import design as envelope_design
from admittance.envelope.design import certify_member
from admittance.examples import paper
from admittance.exceptions import InvalidInputError
from admittance.feedforward import vertices
from admittance.feedforward.channels import lift, theta_to_gains, whitening
from admittance.feedforward.vertices import (
    closed_admittance,
    loop_channel,
    sampled_vertex_program,
    transposed_output_index,
    vertex_program,
)
from admittance.sweep import grid_cases, run_sweep
from admittance.sweep.plant import PlantFamily
from admittance.sweep.schedule import cell_plants, cell_ranges
from admittance.synthesis import design

RATE = 1000.0
UNCERTAINTY = ParameterBox(payload=(-2.0, 2.0), damping_scale=(0.5, 1.5))


@pytest.fixture(scope="module")
def paper_design():
    return design(paper())


def _channels(problem, nom):
    F, L, Q = nom.nominal.F, nom.nominal.L, nom.robust.Q
    ch1, ch2 = lift(problem, F)
    M = whitening(ch1, ch2)
    plants = [problem] + [p for _, p in UNCERTAINTY.plants(problem, 2)]
    return ch1.reparametrize(M), [loop_channel(problem, p, F, L, Q).reparametrize(M) for p in plants], M, plants


def test_the_sampled_program_agrees_with_the_kyp_program(paper_design):
    problem = paper()
    ch1, vch, M, plants = _channels(problem, paper_design)
    F, L, Q = paper_design.nominal.F, paper_design.nominal.L, paper_design.robust.Q
    from admittance.analysis import hinf_norm, passivity
    from admittance.closedloop import nominal_maps

    for c in (None, 2.0):
        kyp = vertex_program(ch1, vch, M, feedthrough=c)
        cut = sampled_vertex_program(ch1, vch, M, feedthrough=c)
        assert kyp.phi is not None and cut.phi is not None
        norms = []
        for sol in (kyp, cut):
            Fd, Fw2 = theta_to_gains(M @ sol.phi, problem.nd, 1, 1)
            norms.append(float(hinf_norm(nominal_maps(problem, F, Fd, Fw2)[0])[0]))
            if c is not None:
                assert abs(Fw2[0, 0]) <= c * (1 + 1e-6)
            K = assemble_controller(problem, F, L, Fd, Fw2, Q)
            for p in plants:  # on the passivity boundary of every plant (the cuts' relaxation: off by at most
                # 1e-6 between them, measured; the envelope design's move towards theta = 0 then certifies it)
                assert passivity(closed_admittance(problem, p, K)).margin >= -1e-5, (c, sol.status)
        # The cuts relax the program between frequencies: its value is at most the KYP one (to the solvers'
        # accuracy), and its gains' exact norm agrees with the KYP gains' to 1 %.
        assert cut.gamma <= kyp.gamma * (1 + 1e-3)
        assert norms[1] == pytest.approx(norms[0], rel=1e-3)


def test_the_envelope_design_with_frequency_cuts_is_certified_like_the_kyp_one(paper_design, monkeypatch):
    box = EnvironmentBox(mass=(0.0, 0.3), damping=(0.0, 0.0), stiffness=(0.0, 0.0))
    ref = design_for_envelope(paper(), box, Deployment(RATE), UNCERTAINTY, nominal=paper_design, max_cells=2000)
    monkeypatch.setattr(vertices, "KYP_MAX_ENTRIES", 0)  # every program by frequency cuts
    cut = design_for_envelope(paper(), box, Deployment(RATE), UNCERTAINTY, nominal=paper_design, max_cells=2000)
    assert "KYP" in ref.design.feedforward.solver and "frequency cuts" in cut.design.feedforward.solver
    assert cut.certified and ref.certified
    assert cut.hinf_envelope == pytest.approx(ref.hinf_envelope, rel=2e-2)
    # Verified on the loops built here: every member passive (exact test on closed_admittance).
    K = cut.design.controller
    for _, p in UNCERTAINTY.plants(paper(), 3):
        assert transposed_output_index(closed_admittance(paper(), p, K))[0]


@pytest.mark.slow
def test_a_margin_at_rounding_with_a_positive_output_index_is_certified(monkeypatch):
    # The 7-joint arm: T_z2w2(0) = 0 for every gain (a stiffness on every joint), so the exact margin is the
    # rounding of a vanishing response at DC (about -7e-11, 'passive within tolerance'); the output index, taken
    # with the Laurent expansion at DC, is 0.8: T + T^H >= 1.6 T T^H >= 0, certified.
    from admittance.config import load_config

    cfg = load_config("examples/arm7.toml")
    p = cfg.problem
    d = design(p)
    T = closed_admittance(p, p, d.controller)
    passive, rho, tol, verdict = transposed_output_index(T)
    assert passive and verdict != "passive" and rho > 0.5
    assert certify_member(p, p, d.controller, 0.0, "own").verdict == "certified"
    assert certify_member(p, p, d.controller, 0.9, "own").verdict == "fails"  # the index is checked still
    # The level-set test's minimiser of that rounding margin lands at w = 0 or anywhere just above it (3e-12 to
    # 7e-8 rad/s measured on a 7-joint cell, by kernel): in the DC regime the rule holds; well above it, it does not.
    import dataclasses

    slowest = float(np.abs(np.linalg.eigvals(T.A)).min())
    real = vertices.transposed_passivity
    for w, verdict in ((3e-8, "certified"), (0.5 * envelope_design.DC_REGIME_RTOL * slowest, "certified"),
                       (2.0 * envelope_design.DC_REGIME_RTOL * slowest, "undecided")):
        with monkeypatch.context() as mp:
            mp.setattr(vertices, "transposed_passivity", lambda G, w=w: dataclasses.replace(real(G), frequency=w))
            assert certify_member(p, p, d.controller, 0.0, "own").verdict == verdict, w
    monkeypatch.setattr(envelope_design, "ENVELOPE_INDEX_FLOOR", math.inf)  # the rule off: undecided
    assert certify_member(p, p, d.controller, 0.0, "own").verdict == "undecided"


def test_cell_ranges_and_plants():
    fam = PlantFamily(paper())
    own = {"payload": 0.0, "damping_scale": 1.0}
    cell = cell_ranges(own, [("payload", -1.0), ("payload", 1.0), ("damping_scale", 1.25)])
    assert cell == {"payload": (-1.0, 1.0), "damping_scale": (1.0, 1.25)}
    plants = cell_plants(fam, own, cell)
    # corners (-1, 1), (-1, 1.25), (1, 1), (1, 1.25) and the neighbours payload -1, 1 (corners already) and
    # damping 1.25: five distinct plants besides the own one.
    assert sorted(plants) == sorted(["payload=-1", "payload=1", "payload=-1, damping_scale=1.25",
                                     "payload=1, damping_scale=1.25", "damping_scale=1.25"])
    for lb, p in plants.items():
        q = dict(own)
        for part in lb.split(", "):
            k, v = part.split("=")
            q[k] = float(v)
        np.testing.assert_array_equal(p.plant.A, fam.problem(q).plant.A)
    # Axes that do not change the plant are no cell.
    assert cell_plants(fam, {"rate": 1000.0}, cell_ranges({"rate": 1000.0}, [("rate", 500.0)])) == {}


def _read(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_a_schedule_designed_with_an_envelope_holds_on_its_whole_cell(tmp_path):
    # The paper joint over payload x friction (3 kg and 0.4 apart): each case designed for its cell; the sweep's own
    # cross-checks (built apart from the design) pass at every neighbour, and here at every corner of each cell too.
    from dataclasses import replace

    from admittance.config import load_config
    from admittance.sweep.schedule import cross_check

    cfg = load_config(None)
    cfg = replace(cfg, problem=replace(cfg.problem, gamma="optimal"))
    axes = {"payload": [0.0, 3.0, 6.0], "damping_scale": [0.2, 0.6, 1.0]}
    cases = grid_cases(axes)
    env = run_sweep(cfg, cases, mode="design", out=tmp_path / "envelope", workers=1, figures=False, progress=False,
                    envelope=True)
    reg = env.summary["regions"]
    assert reg["neighbour_checks"] == 24 and reg["neighbour_checks_passive"] == 24
    rows = _read(tmp_path / "envelope" / "results.csv")
    assert all(not r["error"] for r in rows)
    for r in rows:
        ok, total = (int(v) for v in r["envelope_members"].split("/"))
        assert ok == total >= 4 and float(r["envelope_price"]) >= 1 - 1e-6
    checks = _read(tmp_path / "envelope" / "crosscheck.csv")
    assert len(checks) == 24 and all(c["passive"] == "true" for c in checks)
    sched = json.loads((tmp_path / "envelope" / "schedule.json").read_text())["cases"]
    fam = PlantFamily(cfg.problem)
    near = cases.neighbours()
    params = {c.case_id: c.params for c in cases.cases}
    for cid, entry in sched.items():
        cell = cell_ranges(params[cid], [(a, params[n][a]) for n, a, _ in near[cid]])
        for lo_hi in [(cell["payload"][i], cell["damping_scale"][j]) for i in (0, 1) for j in (0, 1)]:
            at = {"payload": lo_hi[0], "damping_scale": lo_hi[1]}
            row = cross_check(entry["gains"], fam, params[cid], at, rate=RATE)
            assert row["stable"] and row["passive"], (cid, at, row)


def test_envelope_needs_a_design_grid_and_no_declared_ranges(tmp_path):
    cases = grid_cases({"payload": [0.0, 1.0]})
    with pytest.raises(InvalidInputError, match="--mode design"):
        run_sweep(None, cases, mode="evaluate", out=tmp_path / "a", envelope=True, figures=False, progress=False)
    with pytest.raises(InvalidInputError, match="grid cell"):
        run_sweep("examples/paper_limb_envelope.toml", cases, mode="design", out=tmp_path / "b", envelope=True,
                  figures=False, progress=False)


def test_cli_envelope_without_design_mode_is_one_error_line(capsys, tmp_path):
    from admittance.cli import main

    assert main(["sweep", "--grid", "payload=0:1:2", "--envelope", "--out", str(tmp_path / "s")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("error:") and "--mode design" in err[0]


@pytest.mark.slow
def test_why_a_coupled_cell_moves_the_gains_off_the_nominal_optimum():
    # The README's argument, measured: near DC T_z2w2 = jw G1 + O(w^2), passivity needs G1 symmetric (an exact
    # equality of the program); the nominal feedback's static gain from the angles to u is not symmetric, so a
    # stiffness change leaves G1 skew under the nominal gains (on the own plant it is symmetric to rounding), and the
    # feed-forward has to move away from the nominal optimum to restore it on every plant of the cell.
    from admittance.config import load_config

    cfg = load_config("examples/arm7.toml")
    fam = PlantFamily(cfg.problem)
    own = {"stiffness_scale": 5.0 / 6.0}
    p = fam.problem(own)
    d = design(p)
    Ak, Bk, Ck, Dk = d.controller
    static = (Dk - Ck @ np.linalg.solve(Ak, Bk))[:, :p.plant.p]  # angles -> u at DC
    skew_k = float(np.abs(static - static.T).max())
    assert skew_k > 0.01 * float(np.abs(static).max()), skew_k

    def g1_skew(plant):
        A, B, C, _ = closed_admittance(p, plant, d.controller)
        G1 = -C @ np.linalg.solve(A, np.linalg.solve(A, B))
        return float(np.abs(G1 - G1.T).max()), float(np.abs(G1).max())

    own_skew, size = g1_skew(p)
    other_skew, _ = g1_skew(fam.problem({"stiffness_scale": 0.5}))
    assert own_skew < 1e-10 * size
    assert other_skew > 1e-4 * size
    # theta = 0 (the robot under F alone) is not passive on that neighbour: the move towards it cannot help there.
    F, L, Q = d.nominal.F, d.nominal.L, d.robust.Q
    K0 = assemble_controller(p, F, L, 0 * d.feedforward.Fd, 0 * d.feedforward.Fw2, Q)
    assert not transposed_output_index(closed_admittance(p, fam.problem({"stiffness_scale": 0.5}), K0))[0]
    print(f"static gain skew {skew_k:.3g} of {np.abs(static).max():.3g}; G1 skew {other_skew:.3g} of {size:.3g}")


def test_without_the_move_the_tightened_program_certifies_the_members(paper_design, monkeypatch):
    # The program's optimum sits on the passivity boundary of some plant; with no move towards theta = 0 allowed
    # (as on a coupled robot whose theta = 0 is not passive on the other plants), the program tightened to a small
    # output index puts every member strictly inside: certified by the exact tests, at a price.
    box = EnvironmentBox(mass=(0.0, 0.3), damping=(0.0, 0.0), stiffness=(0.0, 0.0))
    monkeypatch.setattr(envelope_design, "RESTORE_FRACTIONS", ())
    monkeypatch.setattr(vertices, "KYP_MAX_ENTRIES", 0)  # by cuts: the optimum is off a vertex by -1e-6 between them
    res = design_for_envelope(paper(), box, Deployment(RATE), UNCERTAINTY, nominal=paper_design, max_cells=2000)
    assert res.certified and "tightened" in res.design.feedforward.note
    assert res.worst_index() > 0
    K = res.design.controller
    for _, p in UNCERTAINTY.plants(paper(), 3):
        assert transposed_output_index(closed_admittance(paper(), p, K))[0]
    monkeypatch.setattr(envelope_design, "TIGHTEN_FRACTIONS", ())  # neither: refused
    from admittance.exceptions import EnvelopeError

    with pytest.raises(EnvelopeError, match="not certified passive"):
        design_for_envelope(paper(), box, Deployment(RATE), UNCERTAINTY, nominal=paper_design, max_cells=2000)


def test_resume_refuses_a_directory_of_the_other_kind_of_schedule(tmp_path):
    cases = grid_cases({"payload": [0.0, 1.0]})
    run_sweep(None, cases, mode="design", out=tmp_path / "s", workers=1, figures=False, progress=False)
    with pytest.raises(InvalidInputError):
        run_sweep(None, cases, mode="design", out=tmp_path / "s", workers=1, figures=False, progress=False,
                  resume=True, envelope=True)


def test_a_declared_deployment_and_index_are_used_by_each_cell(tmp_path):
    text = (open("examples/paper.toml").read().replace("gamma = 11.0", 'gamma = "optimal"')
            + "\n[deployment]\nrate = 500.0\n\n[uncertainty]\npassivity_index = 1.5\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    res = run_sweep(str(cfg), grid_cases({"damping_scale": [0.8, 1.2]}), mode="design", out=tmp_path / "s", workers=1,
                    figures=False, progress=False, envelope=True)
    rows = _read(tmp_path / "s" / "results.csv")
    assert all(not r["error"] for r in rows), rows
    # Without the declared index the cells' worst index is 1.25-1.28 (measured): 1.5 is bought.
    assert all(float(r["envelope_worst_index"]) >= 1.5 for r in rows)
    assert all(r["envelope_align_scale"] == "" for r in rows)  # Theorem 1's Q: no alignment
    assert res.summary["regions"]["neighbour_checks_passive"] == 2


def test_repeated_equalities_of_several_plants_are_merged_into_independent_rows():
    # Two plants with the same G1 rows (one rounded differently), a third whose rows are combinations of them: the
    # zero cone the solver gets has the rank of the rows and a right-hand side consistent to rounding.
    from admittance.feedforward.blocks import Block, independent_equalities

    rng = np.random.default_rng(3)
    A = rng.standard_normal((3, 5))  # 3 rows in 5 variables (Sphi is (variables, rows))
    b = rng.standard_normal(3)
    eqs = [Block(b, np.zeros(3), A.T.copy(), "eq", "a"),
           Block(b + 1e-16 * rng.standard_normal(3), np.zeros(3), (A + 1e-17 * rng.standard_normal(A.shape)).T, "eq", "b"),
           Block(np.array([b[0] + b[1]]), np.zeros(1), (A[0] + A[1])[:, None], "eq", "c")]
    psd = Block(np.eye(2), np.zeros((2, 2)), np.zeros((5, 2, 2)), "psd", "p")
    out, residual = independent_equalities([psd, *eqs])
    assert out[0] is psd and len(out) == 2 and out[1].kind == "eq"
    assert out[1].S0.shape == (3,) and residual < 1e-14
    x = np.linalg.lstsq(out[1].Sphi.T, -out[1].S0, rcond=None)[0]  # a solution of the merged rows solves every block
    for e in eqs:
        assert np.abs(e.S0 + e.Sphi.T @ x).max() < 1e-12
    # A direction no gain moves, with a constant part: reported, to be judged infeasible as a constant block is.
    const = Block(np.array([1e-3]), np.zeros(1), np.zeros((5, 1)), "eq", "const")
    _, residual = independent_equalities([*eqs, const])
    assert residual > 1e-4
    assert independent_equalities([psd, eqs[0]]) == ([psd, eqs[0]], 0.0)  # one equality: left as it is


@pytest.mark.slow
def test_a_coupled_cell_is_certified_without_drowning_the_feedback(monkeypatch):
    # The README's figures: the 7-joint arm's stiffness cell (x 0.5 to x 7/6 around x 5/6) is certified at a price of
    # x7.2 with a force feed-through of 26 (nominal 4.2), under both kernels, and sampled at 1 kHz it is closer to
    # passive than the nominal design. Without the plants' repeated DC equalities merged into independent rows it
    # is the drowning design sessions saw before (x348, ||F_w2|| 1,470).
    from admittance._lti import Sampled
    from admittance.config import load_config
    from admittance.feedforward import blocks
    from admittance.sampled import sampled_passivity

    fam = PlantFamily(load_config("examples/arm7.toml").problem)
    own = {"stiffness_scale": 5.0 / 6.0}
    p = fam.problem(own)
    nom = design(p)
    plants = cell_plants(fam, own, cell_ranges(own, [("stiffness_scale", 0.5), ("stiffness_scale", 7.0 / 6.0)]))
    z = ((0.0, 0.0),) * p.plant.q2
    ed = design_for_envelope(p, EnvironmentBox(z, z, z), Deployment(RATE), plants, nominal=nom)
    assert ed.certified and "tightened" not in ed.design.feedforward.note
    fw2, fw2_nom = (float(np.linalg.norm(d.feedforward.Fw2, 2)) for d in (ed.design, nom))
    assert 2 < ed.price < 10 and fw2 < 10 * fw2_nom
    for _, pl in plants.items():  # the loops built here: passive on every plant of the cell
        assert transposed_output_index(closed_admittance(p, pl, ed.design.controller))[0]
    margin = sampled_passivity(p, Sampled(ed.design.sampled_controller(RATE).system, 1 / RATE), RATE).margin
    margin_nom = sampled_passivity(p, Sampled(nom.sampled_controller(RATE).system, 1 / RATE), RATE).margin
    assert margin_nom < 1000 * margin  # nominal -6.3e-5, the cell's design -6.6e-11 (both negative or rounding)
    print(f"price {ed.price:.4g}, ||F_w2|| {fw2:.4g} (nominal {fw2_nom:.3g}); sampled margin {margin:.3g} "
          f"(nominal {margin_nom:.3g})")
    with monkeypatch.context() as mp:
        mp.setattr(blocks, "independent_equalities", lambda bl: (list(bl), 0.0))
        drowned = design_for_envelope(p, EnvironmentBox(z, z, z), Deployment(RATE), plants, nominal=nom)
        assert drowned.price > 100
    # Without the DC-regime rule the outcome depends on the kernel (where the minimiser of a rounding margin lands):
    # drowned on Haswell/Zen (x345), the same x7.16 under Prescott; test_a_margin_at_rounding_... tests the rule.
