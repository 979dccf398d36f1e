"""Design to the envelope (issue #23, item 3): the paper joint at 1 kHz with payload and friction uncertainty.

One row: :func:`admittance.envelope.design_for_envelope` on the paper joint at 1 kHz, no delay, payload
+-2 kg at 0.3 m and friction x 0.5-1.5, for a limb of up to 0.6 kg m^2 (the largest box this controller
structure certifies in seconds; the full box is the second row, see
:mod:`admittance.envelope.design`). The time is the whole call (nominal design, the vertex program and its bisection on the
feed-through bound, the members' exact certificates, the verified box on the five program plants); the
design steps alone are in the note. Target (issue #23): the paper envelope design < 5 s.

A second row (full runs only): the issue's full box (limb to 1 kg m^2, damping to 5, contact to 1e3
N m/rad) with a passivity index of 1, ``examples/paper_envelope.toml``: certified, and minutes long (the
box certificates of five plants; they are cached on disk for later commands, not here).

A fourth row (full runs only): the Panda (URDF, joint space) designed for one cell of the README's pose schedule
with the aligned ``Q`` (``align_stiffness``); a fifth: ``examples/panda_urdf_joints_envelope.toml``, the same
robot designed from its configuration for a +-0.1 rad box on all 7 joints (1 kHz, one sample of delay). Target
(issue #23): the Panda envelope design < 60 s; the issue's Cartesian Panda (``examples/panda_envelope.toml``) is
refused with the proof (see the README).

A third row: the 50 x 50 Z-width map of the exported paper controller at 1 kHz (limb mass 0-1 kg m^2 x
contact stiffness 0-1e3 N m/rad, no damping; :func:`admittance.envelope.zwidth_map`). Target (issue #23): < 10 s.
"""

from __future__ import annotations

import os
import time

from _harness import row


def _full_box() -> dict:
    """The issue's full box on the paper joint with a passivity index of 1 (examples/paper_envelope.toml), uncached."""
    from admittance.envelope import Deployment, EnvironmentBox, ParameterBox, design_for_envelope
    from admittance.examples import paper

    box = EnvironmentBox(mass=(0.0, 1.0), damping=(0.0, 5.0), stiffness=(0.0, 1e3))
    unc = ParameterBox(payload=(-2.0, 2.0), damping_scale=(0.5, 1.5))
    old = os.environ.get("ADMITTANCE_CACHE")
    os.environ["ADMITTANCE_CACHE"] = "off"  # the box certificates computed, not read back
    try:
        t0 = time.perf_counter()
        res = design_for_envelope(paper(), box, Deployment(1000.0), unc, index=1.0)
        t = time.perf_counter() - t0
    finally:
        if old is None:
            os.environ.pop("ADMITTANCE_CACHE", None)
        else:
            os.environ["ADMITTANCE_CACHE"] = old
    design_s = res.timings["nominal_design"] + res.timings["program_and_screen"] + res.timings["members_exact"]
    cells = sum(b.evaluated for b in res.box.values())
    return row("paper envelope design (issue #23 box)", "paper, 1 kHz, limb [0, 1], damping [0, 5], contact [0, 1e3], "
               "index 1, 4 vertex plants", t, {},
               accuracy={"price ||T_z1w2||": res.price, "certified": float(res.certified), "cells": float(cells)},
               target="< 5 s", met=t < 5.0,
               note=f"design steps {design_s:.2f} s (target met by these alone: {design_s < 5.0}), box "
                    f"verification {res.timings['box_stability']:.1f} s over {cells} cells")


def _panda_cell() -> dict:
    """The Panda (URDF, joint space) designed for one cell of the README's pose schedule, with the aligned Q."""
    label = "Panda envelope design (pose cell, aligned Q)"
    size = "Panda URDF joints, q2 -0.844, q4 -2.244, cell +-0.089 rad (8 plants), 1 kHz"
    try:
        from admittance.config import load_config
        from admittance.envelope import Deployment, EnvironmentBox, design_for_envelope
        from admittance.sweep.plant import PlantFamily
        from admittance.sweep.schedule import cell_plants, cell_ranges

        fam = PlantFamily(load_config(os.path.join(os.path.dirname(__file__), "..", "examples",
                                                   "panda_urdf_joints.toml")).problem)
    except Exception as exc:  # the robots extra or the Panda's URDF missing
        return row(label, size, float("nan"), {}, target="< 60 s", met=None, note=f"skipped: {exc}")
    h = 0.8 / 9
    own = {"q2": -1.2 + 4 * h, "q4": -2.6 + 4 * h}
    t0 = time.perf_counter()
    p = fam.problem(own)
    plants = cell_plants(fam, own, cell_ranges(own, [(k, v + s) for k, v in own.items() for s in (-h, h)]))
    z = ((0.0, 0.0),) * p.plant.q2
    res = design_for_envelope(p, EnvironmentBox(z, z, z), Deployment(1000.0), plants, align_stiffness=True)
    t = time.perf_counter() - t0
    al = res.alignment
    return row(label, size, t, {}, accuracy={"price ||T_z1w2||": res.price, "certified": float(res.certified),
                                             "||T_z1w1|| aligned": al.hinf_z1w1 if al else float("nan")},
               target="< 60 s", met=t < 60.0,
               note=f"||T_z1w1|| {al.hinf_z1w1_theorem1:.4g} (Theorem 1's Q) -> {al.hinf_z1w1:.4g}, gamma "
                    f"{al.gamma:.4g}"
               if al else "")


def _panda_pose_box() -> dict:
    """examples/panda_urdf_joints_envelope.toml: the Panda (joint space) for a +-0.1 rad pose box on 7 joints."""
    label = "Panda envelope design (+-0.1 rad pose box, config)"
    size = "Panda URDF joints, 7-joint pose box: 15 program plants, 128 corners certified, 1 kHz, 1 sample delay"
    try:
        from admittance.config import load_config
        from admittance.frontend import envelope_design
        from admittance.synthesis import design

        cfg = load_config(os.path.join(os.path.dirname(__file__), "..", "examples", "panda_urdf_joints_envelope.toml"))
    except Exception as exc:  # the robots extra or the Panda's URDF missing
        return row(label, size, float("nan"), {}, target="< 60 s", met=None, note=f"skipped: {exc}")
    t0 = time.perf_counter()
    res = envelope_design(cfg, design(cfg.problem, gamma="optimal", gamma_margin=cfg.gamma_margin))
    t = time.perf_counter() - t0
    assert res is not None
    tm = res.timings
    return row(label, size, t, {}, accuracy={"price ||T_z1w2||": res.price, "certified": float(res.certified),
                                             "members": float(len(res.members))},
               target="< 60 s", met=t < 60.0,
               note=f"program and screen {tm['program_and_screen']:.1f} s, members' exact tests "
                    f"{tm['members_exact']:.1f} s; the Cartesian Panda (examples/panda_envelope.toml) is refused "
                    "with the proof at DC (README)")


def rows(quick: bool) -> list[dict]:
    from admittance.envelope import Deployment, EnvironmentBox, ParameterBox, design_for_envelope
    from admittance.examples import paper

    mass = 0.5 if quick else 0.6
    box = EnvironmentBox(mass=(0.0, mass), damping=(0.0, 0.0), stiffness=(0.0, 0.0))
    unc = ParameterBox(payload=(-2.0, 2.0), damping_scale=(0.5, 1.5))
    t0 = time.perf_counter()
    res = design_for_envelope(paper(), box, Deployment(1000.0), unc, box_members="nominal" if quick else "all",
                              max_cells=300)
    t = time.perf_counter() - t0
    design_s = res.timings["nominal_design"] + res.timings["program_and_screen"] + res.timings["members_exact"]
    rows_ = [row("envelope design + verified box", f"paper, 1 kHz, limb [0, {mass:g}], 4 vertex plants", t, {},
                accuracy={"price ||T_z1w2||": res.price, "|Fw2| bound": res.feedthrough or 0.0,
                          "worst output index": res.worst_index()},
                target="design < 5 s", met=None if quick else design_s < 5.0,
                note=f"design steps {design_s:.2f} s, box verification {res.timings['box_stability']:.2f} s; "
                     f"||T_z1w2|| {res.hinf_nominal:.4g} -> {res.hinf_envelope:.4g}")]
    if not quick:
        rows_.append(_full_box())
        rows_.append(_panda_cell())
        rows_.append(_panda_pose_box())
    import numpy as np

    from admittance._lti import SS
    from admittance.envelope import zwidth_map
    from admittance.export import deploy
    from admittance.synthesis import design

    n = 20 if quick else 50
    dep = deploy(design(paper()), 1000.0, measure_float=False)
    K = SS(dep.A, dep.B, dep.C, dep.D)
    t0 = time.perf_counter()
    zmap = zwidth_map(paper(), K, Deployment(1000.0), np.linspace(0.0, 1.0, n), np.linspace(0.0, 1e3, n))
    t = time.perf_counter() - t0
    rows_.append(row("Z-width map", f"paper, 1 kHz, {n} x {n} (mass x stiffness)", t, {},
                     accuracy={"stable fraction": float(np.mean(zmap.stable))},
                     target="< 10 s", met=None if quick else t < 10.0,
                     note=f"largest stable limb mass on the grid {zmap.largest_stable_mass():.4g} kg m^2"))
    return rows_
