"""The payload as a point mass against its weight alone, and the deployed controller against the continuous one (issue 24 item 3).

For each URDF example given (default ``planar_arm`` and ``panda_cartesian``), the nonlinear robot
simulation of ``admittance simulate`` three times: the deployed controller with the payload as a
point mass on the link (what ``simulate`` runs), the same controller with the payload's weight only
(``RobotScenario(payload_inertia=False)``, the earlier model), and the continuous design's sampled
controller with the weight only (the earlier ``simulate``). Prints the metrics and the changes the
README quotes (after-payload velocity error, peak joint torques)::

    PYTHONPATH=src python scripts/payload_mass.py planar_arm panda_cartesian
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from admittance.config import load_config
from admittance.export.simulated import simulation_controllers
from admittance.robots.simulate import simulate_robot
from admittance.synthesis import design

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
KEYS = ("rms_position_before", "rms_position_after", "rms_velocity_before", "rms_velocity_after", "peak_torque_ratio")


def main(names: list[str]) -> None:
    for name in names or ["planar_arm", "panda_cartesian"]:
        cfg = load_config(EXAMPLES / f"{name}.toml")
        d = design(cfg.problem, gamma=cfg.problem.gamma, gamma_margin=cfg.gamma_margin)
        rate = cfg.scenario.rate
        deployed = simulation_controllers(d, rate).controllers["complementary"]
        runs = {"deployed, mass": (deployed, True), "deployed, weight": (deployed, False),
                "continuous, weight": (d.sampled_controller(rate), False)}
        m = {}
        for label, (K, inertia) in runs.items():
            sim = simulate_robot(cfg.problem, {"complementary": K}, replace(cfg.scenario, payload_inertia=inertia))
            m[label] = sim.metrics["complementary"]
            print(name, label, {k: f"{m[label][k]:.6g}" for k in KEYS},
                  "peak torque", [f"{v:.4g}" for v in m[label]["peak_torque"]])
        a, b, c = m["deployed, mass"], m["deployed, weight"], m["continuous, weight"]
        for k in ("rms_position_after", "rms_velocity_after"):
            print(f"{name} {k}: mass against weight {100 * (a[k] / b[k] - 1):+.2f} %; "
                  f"deployed against continuous {100 * (b[k] / c[k] - 1):+.4f} %")
        print(f"{name} peak torque per joint, mass against weight [%]:",
              [f"{100 * (x / y - 1):+.1f}" for x, y in zip(a["peak_torque"], b["peak_torque"])])


if __name__ == "__main__":
    main(sys.argv[1:])
