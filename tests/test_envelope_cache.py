"""The disk cache of box certificates (admittance.envelope.cache): same inputs, same stored verdict; any other
input, code or kernel, another key; a damaged entry or an unwritable directory never changes a verdict."""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest

from admittance._lti import SS
from admittance.envelope import Deployment, EnvironmentBox, box_stability
from admittance.envelope import cache as cache_mod
from admittance.examples import paper

T = 1e-3
BOX = EnvironmentBox(mass=(0.0, 0.5), damping=(0.0, 0.0), stiffness=(0.0, 50.0))


def wall(stiffness: float, damping: float) -> SS:
    return SS(np.zeros((1, 1)), np.array([[1.0, 0.0]]), np.array([[damping / T]]),
              np.array([[-stiffness - damping / T, 0.0]]))


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("ADMITTANCE_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _same(a, b) -> None:
    assert (a.verdict, a.certified, a.evaluated, a.worst_radius, a.undecided, a.unstable_point) == \
           (b.verdict, b.certified, b.evaluated, b.worst_radius, b.undecided, b.unstable_point)


def test_a_certificate_is_stored_once_and_read_back(cache_dir, monkeypatch):
    K = wall(3000.0, 1.0)
    first = box_stability(paper(), K, Deployment(1000.0), BOX, max_cells=400)
    files = list(cache_dir.glob("box-*.json"))
    assert first.verdict == "stable" and len(files) == 1
    calls = []
    real = box_stability.__globals__["_box_stability"]
    monkeypatch.setitem(box_stability.__globals__, "_box_stability", lambda *a, **k: calls.append(1) or real(*a, **k))
    second = box_stability(paper(), K, Deployment(1000.0), BOX, max_cells=400)
    _same(first, second)
    assert not calls  # read back, not recomputed
    # Any other input is another entry: the controller, the box, the budget, the rate.
    box_stability(paper(), wall(3000.0, 1.5), Deployment(1000.0), BOX, max_cells=400)
    box_stability(paper(), K, Deployment(1000.0), EnvironmentBox(mass=(0.0, 0.4), damping=(0.0, 0.0), stiffness=(0.0, 50.0)), max_cells=400)
    box_stability(paper(), K, Deployment(1000.0), BOX, max_cells=401)
    assert len(calls) == 3 and len(list(cache_dir.glob("box-*.json"))) == 4


def test_an_unstable_verdict_round_trips(cache_dir):
    K = wall(15000.0, 0.0)
    box = EnvironmentBox(mass=(0.0, 0.0), damping=(0.0, 0.0), stiffness=(0.0, 2000.0))
    a = box_stability(paper(), K, Deployment(1000.0), box, max_cells=400)
    b = box_stability(paper(), K, Deployment(1000.0), box, max_cells=400)
    assert a.verdict == "unstable"
    _same(a, b)
    assert b.unstable_radius == a.unstable_radius and b.box == box


def test_code_and_kernel_are_part_of_the_key(cache_dir, monkeypatch):
    K = wall(3000.0, 1.0)
    box_stability(paper(), K, Deployment(1000.0), BOX, max_cells=400)
    cache_mod.code_fingerprint.cache_clear()
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Prescott-not-this-one")
    try:
        box_stability(paper(), K, Deployment(1000.0), BOX, max_cells=400)
        assert len(list(cache_dir.glob("box-*.json"))) == 2
    finally:
        cache_mod.code_fingerprint.cache_clear()


def test_a_damaged_entry_is_recomputed_and_off_means_off(cache_dir, monkeypatch):
    K = wall(3000.0, 1.0)
    first = box_stability(paper(), K, Deployment(1000.0), BOX, max_cells=400)
    (path,) = cache_dir.glob("box-*.json")
    for garbage in ("{not json", json.dumps({"format": 1, "value": {"verdict": "sure"}}), ""):
        path.write_text(garbage)
        _same(box_stability(paper(), K, Deployment(1000.0), BOX, max_cells=400), first)
    assert json.loads(path.read_text())["value"]["verdict"] == "stable"  # rewritten
    monkeypatch.setenv("ADMITTANCE_CACHE", "off")
    assert cache_mod.cache_directory() is None
    _same(box_stability(paper(), K, Deployment(1000.0), BOX, max_cells=400), first)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only directory")
def test_an_unwritable_directory_leaves_the_result_uncached(tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    monkeypatch.setenv("ADMITTANCE_CACHE", str(ro))
    try:
        r = box_stability(paper(), wall(3000.0, 1.0), Deployment(1000.0), BOX, max_cells=400)
        assert r.verdict == "stable" and not list(ro.iterdir())
    finally:
        ro.chmod(0o700)


def test_a_file_in_the_way_leaves_the_result_uncached(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("ADMITTANCE_CACHE", str(blocker / "sub"))
    t = time.perf_counter()
    r = box_stability(paper(), wall(3000.0, 1.0), Deployment(1000.0), BOX, max_cells=400)
    assert r.verdict == "stable" and time.perf_counter() - t < 60


def test_export_reads_back_the_boxes_design_certified(cache_dir, tmp_path, monkeypatch, capsys):
    """``design`` then ``export`` of one configuration: the export's design and certificate recompute no box."""
    from _problems import EXAMPLES
    from admittance.cli import main
    from admittance.envelope import coverage

    cfg = str(EXAMPLES / "paper_limb_envelope.toml")
    assert main(["design", cfg, "--json"]) == 0
    stored = len(list(cache_dir.glob("box-*.json")))
    assert stored >= 5  # the nominal plant and the four vertex plants
    calls = []
    real = coverage._box_stability
    monkeypatch.setattr(coverage, "_box_stability", lambda *a, **k: calls.append(1) or real(*a, **k))
    capsys.readouterr()
    assert main(["export", cfg, "--rate", "1000", "--out", str(tmp_path / "out"), "--format", "json"]) == 0
    doc = json.loads((tmp_path / "out" / "admittance_controller.json").read_text())
    assert doc["certificates"]["envelope"]["coupled_stability"]["verdict"] == "stable"
    assert not calls, f"{len(calls)} box(es) recomputed"
