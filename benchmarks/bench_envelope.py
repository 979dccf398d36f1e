"""Design to the envelope (issue #23, item 3): the paper joint at 1 kHz with payload and friction uncertainty.

One row: :func:`admittance.envelope.design_for_envelope` on the paper joint at 1 kHz, no delay, payload
+-2 kg at 0.3 m and friction x 0.5-1.5, for a limb of up to 0.6 kg m^2 (the largest box this controller
structure certifies in reasonable time; the issue's full target box is refused, see
:mod:`admittance.envelope.design`). The time is the whole call (nominal design, the vertex program and its bisection on the
feed-through bound, the members' exact certificates, the verified box on the five program plants); the
design steps alone are in the note. Target (issue #23): the paper envelope design < 5 s.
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
    return [row("envelope design + verified box", f"paper, 1 kHz, limb [0, {mass:g}], 4 vertex plants", t, {},
                accuracy={"price ||T_z1w2||": res.price, "|Fw2| bound": res.feedthrough or 0.0,
                          "worst output index": res.worst_index()},
                target="design < 5 s", met=None if quick else design_s < 5.0,
                note=f"design steps {design_s:.2f} s, box verification {res.timings['box_stability']:.2f} s; "
                     f"||T_z1w2|| {res.hinf_nominal:.4g} -> {res.hinf_envelope:.4g}")]
