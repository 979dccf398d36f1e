"""The one problem hash (issue 21 section 2): :func:`admittance.provenance.problem_hash`.

``design --json`` (``provenance.problem_sha256``), ``export`` (JSON and C header) and
``report`` write this one value; ``tests/test_report.py`` checks that the four agree on the
paper's problem.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from admittance import export
from admittance.config import load_config
from admittance.provenance import problem_hash

#: ``admittance design --json`` on examples/paper.toml, version 0.1.0 before issue 21 (the value stored
#: design files carry); the export wrote 570f8b... then, because it also hashed gamma.
PAPER_SHA256 = "a0c3e2e9fefb1bd293c810bd7d47d14f3b337e8fa35674b4410477ff99dfe85a"


def paper():
    return load_config(Path(__file__).resolve().parents[1] / "examples" / "paper.toml").problem


def test_paper_problem_keeps_its_hash():
    assert problem_hash(paper()) == PAPER_SHA256


def test_export_uses_the_same_definition():
    assert export.problem_hash is problem_hash


def test_hash_is_the_matrices_not_the_design_settings():
    p = paper()
    h = problem_hash(p)
    assert problem_hash(replace(p, gamma="optimal")) == h == problem_hash(replace(p, gamma=12.0))
    # Any matrix entry, by one rounding unit, changes it.
    A = p.plant.A.copy()
    A[1, 1] = np.nextafter(A[1, 1], 0.0)
    assert problem_hash(replace(p, plant=replace(p.plant, A=A))) != h
    Bd = p.desired.Bd.copy()
    Bd[1, 0] = np.nextafter(Bd[1, 0], 0.0)
    assert problem_hash(replace(p, desired=replace(p.desired, Bd=Bd))) != h


def test_tracking_weight_on_the_desired_state_is_part_of_the_problem():
    p = paper()
    C1d = np.array(p.C1d, dtype=float)
    assert problem_hash(replace(p, C1d=C1d)) == problem_hash(p)  # C1d = C1 given explicitly: the same problem
    C1d[0, 0] *= 2.0
    assert problem_hash(replace(p, C1d=C1d)) != problem_hash(p)
