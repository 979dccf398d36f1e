"""Design to the envelope (issue #23, item 3): the paper joint at 1 kHz with payload and friction uncertainty.

One row: :func:`admittance.envelope.design_for_envelope` on the paper joint at 1 kHz, no delay, payload
+-2 kg at 0.3 m and friction x 0.5-1.5, for a limb of up to 0.6 kg m^2 (the largest box this controller
structure certifies in reasonable time; the issue's full target box is refused, see
:mod:`admittance.envelope.design`). The time is the whole call (nominal design, the vertex program and its bisection on the
feed-through bound, the members' exact certificates, the verified box on the five program plants); the
design steps alone are in the note. Target (issue #23): the paper envelope design < 5 s.

A second row: the 50 x 50 Z-width map of the exported paper controller at 1 kHz (limb mass 0-1 kg m^2 x
contact stiffness 0-1e3 N m/rad, no damping; :func:`admittance.envelope.zwidth_map`). Target (issue #23): < 10 s.
"""

from __future__ import annotations

import time

from _harness import row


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
