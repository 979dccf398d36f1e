"""Figures, CSV and files in the robot's units (issue 24 item 5).

The figures' labels are read back from the saved SVG (matplotlib writes each text as a comment
``<!-- label -->`` before its glyphs), the CSV headers from the files, the file modes from the
file system under the umasks 022 and 077.
"""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from admittance._lti import SS

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def svg_texts(path: Path) -> list[str]:
    """The texts of a matplotlib SVG, in drawing order."""
    return re.findall(r"<!-- (.*?) -->", path.read_text(encoding="utf-8"))


def _two_channel_admittance() -> tuple[SS, SS]:
    A = np.diag([-2.0, -3.0])
    return SS(A, np.eye(2), np.eye(2), np.zeros((2, 2))), SS(A * 1.1, np.eye(2), np.eye(2), np.zeros((2, 2)))


def test_bode_names_channels_and_units(tmp_path):
    from admittance.plots import plot_bode, plot_passivity

    closed, desired = _two_channel_admittance()
    paths = plot_bode(closed, desired, tmp_path, channels=["x", "z"], unit="m/s per N")
    texts = svg_texts(next(p for p in paths if p.suffix == ".svg"))
    assert "magnitude [dB] (m/s per N)" in texts
    assert {"closed loop x", "closed loop z", "desired x", "desired z"} <= set(texts)
    assert not any("θ" in t or "rad/s per N·m" in t or "[0,0]" in t for t in texts), texts
    svg = next(p for p in paths if p.suffix == ".svg").read_text()
    # One colour per channel (C0, C1), the desired model dashed in the channel's colour.
    assert "#1f77b4" in svg and "#ff7f0e" in svg
    assert "stroke-dasharray" in svg
    from admittance.analysis import passivity

    texts = svg_texts(next(p for p in plot_passivity(closed, passivity(closed), tmp_path, unit="m/s per N")
                           if p.suffix == ".svg"))
    assert "λ_min of the Hermitian part [m/s per N]" in texts


def _robot_sim() -> SimpleNamespace:
    t = np.linspace(0, 2, 50)
    one = np.stack([np.sin(t), np.cos(t)], axis=1)
    return SimpleNamespace(
        time=t, force=one * 5, desired=one * 0.01, desired_velocity=one * 0.01,
        motion={"complementary": one * 0.011, "nominal": one * 0.012},
        velocity={"complementary": one * 0.011, "nominal": one * 0.012},
        q={"complementary": np.zeros((50, 3)), "nominal": np.zeros((50, 3))},
        torque={"complementary": np.ones((50, 3)), "nominal": np.ones((50, 3))},
        onset=1.0, axes=("x", "z"), units=(("N", "m", "m/s"), ("N", "m", "m/s")),
        joints=("shoulder", "elbow", "wrist"), joint_units=(("rad", "N·m"),) * 3)


def test_robot_motion_units_and_the_complementary_curve_on_top(tmp_path):
    from admittance.plots import plot_robot_motion

    svg = next(p for p in plot_robot_motion(_robot_sim(), tmp_path) if p.suffix == ".svg")
    texts = svg_texts(svg)
    assert {"x [m]", "z [m]", "measured force [N]", "w2 x [N]", "w2 z [N]"} <= set(texts), texts
    assert "measured force" not in texts  # the force axis has its unit
    text = svg.read_text()
    # Drawn last (document order is drawing order): the complementary line, over the nominal one (dashed).
    lines = re.findall(r'<g id="line2d_\d+">\s*<path d="[^"]*"[^>]*style="([^"]*)"', text)
    blue, orange = "stroke: #1f77b4", "stroke: #ff7f0e"
    first_axes = [s for s in lines if blue in s or orange in s][:2]
    assert orange in first_axes[0] and "stroke-dasharray" in first_axes[0]
    assert blue in first_axes[1] and "stroke-dasharray" not in first_axes[1]


def test_robot_csv_header_has_units_by_the_one_scheme(tmp_path):
    from admittance.output import csv_column
    from admittance.robots.cli import write_robot_csv

    (path, _) = write_robot_csv(_robot_sim(), tmp_path)
    header = path.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header == ["time [s]", "w2_x [N]", "w2_z [N]", "p_d_x [m]", "p_d_z [m]", "p_x [m]", "p_z [m]",
                      "v_d_x [m/s]", "v_d_z [m/s]", "v_x [m/s]", "v_z [m/s]", "q_shoulder [rad]", "q_elbow [rad]",
                      "q_wrist [rad]", "tau_shoulder [N·m]", "tau_elbow [N·m]", "tau_wrist [N·m]"]
    assert all(re.fullmatch(r"[A-Za-z0-9_\[\]]+ \[[^\]]+\]", h) for h in header)
    assert csv_column("u", "", 0) == "u[0] [unspecified]"


@pytest.mark.slow
def test_state_space_csv_says_its_units_are_unspecified(tmp_path, capsys):
    from admittance.cli import main
    from admittance.examples import paper

    p = paper()  # the paper's joint as a raw state-space model: no units known
    lines = ["[plant]", 'model = "state-space"']
    lines += [f"{k} = {np.asarray(v).tolist()}" for k, v in p.plant.matrices().items()]
    lines += ["[desired]", f"Ad = {p.desired.Ad.tolist()}", f"Bd = {p.desired.Bd.tolist()}", "[robust]", "gamma = 11.0"]
    cfg = tmp_path / "ss.toml"
    cfg.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o"
    assert main(["simulate", str(cfg), "--duration", "12", "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    header = (out / "simulation_complementary.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["time [s]", "tau[0] [unspecified]", "z2[0] [unspecified]"]
    assert all(h.endswith("]") and " [" in h for h in header)


def test_histograms_show_no_rounding_noise_around_an_offset(monkeypatch, tmp_path):
    from admittance.sweep import summary

    drawn = []
    monkeypatch.setattr(summary, "_save", lambda fig, figdir, name: drawn.append(fig) or figdir / f"{name}.png")
    rng = np.random.default_rng(0)
    rows = [{"passivity_margin": float(m), "hinf_z1w2": float(h), "sampled_coupled_slowest_pole": -2.1491317 + float(e),
             "sampled_margin": 0.3 + 1e-6 * float(e2)}
            for m, h, e, e2 in zip(rng.normal(size=40), rng.uniform(4, 10, 40), 1e-13 * rng.normal(size=40),
                                   rng.normal(size=40))]
    summary.draw_histograms(rows, tmp_path)
    (fig,) = drawn
    by_title = {ax.get_title().split("\n")[0]: ax for ax in fig.axes}
    pole = by_title["sampled_coupled_slowest_pole"]
    assert not pole.patches and "every case -2.1491317" in pole.texts[0].get_text()  # a note, not a histogram
    narrow = by_title["sampled_margin"]
    assert "minus its median 0.3" in narrow.get_title() and narrow.patches
    assert all(abs(p.get_x()) < 1e-4 for p in narrow.patches)  # relative to the median: no 0.3 offset on the ticks
    assert len(by_title["hinf_z1w2"].get_xticks()) <= 6  # few ticks: none overlap at this width


def _modes(directory: Path) -> dict[str, int]:
    return {str(p.relative_to(directory)): stat.S_IMODE(p.stat().st_mode) for p in directory.rglob("*") if p.is_file()}


@pytest.mark.slow
@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_every_output_file_has_the_mode_the_umask_gives(tmp_path, umask):
    """simulate --out, export, report and a sweep with its figures: every file 0666 & ~umask."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}

    def run(*args: str) -> None:
        proc = subprocess.run([sys.executable, "-m", "admittance", *args], capture_output=True, text=True, env=env,
                              preexec_fn=lambda: os.umask(umask), timeout=600)
        assert proc.returncode == 0, proc.stderr

    run("simulate", "--duration", "12", "--out", str(tmp_path / "sim"))
    run("export", "--rate", "1000", "--out", str(tmp_path / "c"))
    run("report", "--out", str(tmp_path / "report.html"))
    run("sweep", "--grid", "payload=-1:1:3", "--grid", "damping_scale=0.8:1.2:2", "--workers", "2",
        "--out", str(tmp_path / "sweep"), "--json")
    modes = _modes(tmp_path)
    assert any(k.startswith("sweep/figures/") for k in modes) and "report.html" in modes
    assert any(k.startswith("sim/") and k.endswith(".svg") for k in modes)
    expected = 0o666 & ~umask
    assert {k: oct(v) for k, v in modes.items() if v != expected} == {}
    assert json.loads((tmp_path / "sweep" / "summary.json").read_text())


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the umask from /proc (Linux)")
def test_new_file_mode_reads_the_umask_without_setting_it(monkeypatch):
    """Setting the umask to read it would change it for every thread for a moment: it is read, not set."""
    from admittance.output import new_file_mode

    old = os.umask(0o027)
    try:
        monkeypatch.setattr(os, "umask", lambda *_: pytest.fail("os.umask called"))
        assert new_file_mode() == 0o640
    finally:
        monkeypatch.undo()
        os.umask(old)
