"""The HTML report (issue 16): content, self-containment, and a real headless Chromium opening it.

Chromium (Debian package ``chromium``) is driven through the DevTools protocol over
``--remote-debugging-pipe`` (file descriptors 3 and 4, NUL-separated JSON; no library
needed): every network request, console message and uncaught exception of the page is
recorded, the DOM is read after the load event, and a full-page screenshot is taken.
The test setup installs the package when it is missing and we are root
(``apt-get update && apt-get install -y chromium``); otherwise the browser tests skip
with the reason.
"""

from __future__ import annotations

import io
import json
import os
import re
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from admittance.cli import main
from admittance.config import load_config
from admittance.report import build_report, tolerances, write_report

# The report is built once per module (about 10 s) and Chromium is started: the tests that use them are
# marked slow, the others run in the edit-test loop (`make test-fast`).

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-default-apps", "--disable-extensions", "--mute-audio", "--hide-scrollbars"]


def _find_chromium() -> str | None:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return "/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None


@pytest.fixture(scope="session")
def chromium() -> str:
    """Path of the Chromium binary; installed from Debian when missing and we are root, else skip."""
    path = _find_chromium()
    if path is None and hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("apt-get"):
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        try:
            subprocess.run(["apt-get", "update"], check=True, capture_output=True, env=env, timeout=600)
            subprocess.run(["apt-get", "install", "-y", "--no-install-recommends", "chromium"], check=True,
                           capture_output=True, env=env, timeout=1200)
        except (subprocess.SubprocessError, OSError) as exc:
            pytest.skip(f"Chromium is not installed and apt-get install chromium failed: {exc}")
        path = _find_chromium()
    if path is None:
        pytest.skip("Chromium (Debian package 'chromium') is not installed and cannot be installed "
                    "(not root, or no apt-get)")
    return path


class DevTools:
    """A minimal DevTools-protocol client over Chromium's ``--remote-debugging-pipe``."""

    def __init__(self, binary: str, profile: str) -> None:
        to_r, self._to_w = os.pipe()  # we write commands, Chromium reads them on fd 3
        self._from_r, from_w = os.pipe()  # Chromium writes replies on fd 4

        def fds() -> None:  # in the child: the pipe ends become fds 3 and 4 (via copies, in case they collide)
            a, b = os.dup(to_r), os.dup(from_w)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self._stderr = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-pipe", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._stderr,
            pass_fds=(3, 4), preexec_fn=fds)
        os.close(to_r)
        os.close(from_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict] = []

    def _read(self, timeout: float) -> dict | None:
        end = time.monotonic() + timeout
        while b"\0" not in self._buf:
            left = end - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([self._from_r], [], [], left)
            if ready:
                chunk = os.read(self._from_r, 1 << 20)
                if not chunk:
                    self._stderr.seek(0)
                    tail = self._stderr.read().decode(errors="replace")[-2000:]
                    raise RuntimeError(f"Chromium closed the DevTools pipe; its stderr ends with: {tail}")
                self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def send(self, method: str, params: dict | None = None, session: str | None = None, timeout: float = 60) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._to_w, json.dumps(msg).encode() + b"\0")
        end = time.monotonic() + timeout
        while True:
            reply = self._read(max(0.0, end - time.monotonic()))
            if reply is None:
                raise TimeoutError(f"no reply to {method}")
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_for(self, method: str, timeout: float = 60) -> dict:
        for ev in self.events:
            if ev.get("method") == method:
                return ev
        end = time.monotonic() + timeout
        while True:
            ev = self._read(max(0.0, end - time.monotonic()))
            if ev is None:
                raise TimeoutError(f"no {method} event")
            self.events.append(ev)
            if ev.get("method") == method:
                return ev

    def drain(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (ev := self._read(max(0.0, end - time.monotonic()))) is not None:
            self.events.append(ev)

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout=10)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._to_w)
        os.close(self._from_r)
        self._stderr.close()


def open_page(binary: str, path: Path, width: int = 1200) -> dict:
    """Load ``path`` in headless Chromium; its requests, console messages, errors, DOM and a full screenshot."""
    import base64

    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile:
        dt = DevTools(binary, profile)
        try:
            target = dt.send("Target.createTarget", {"url": "about:blank"})["targetId"]
            sid = dt.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
            for domain in ("Network", "Runtime", "Log", "Page"):
                dt.send(f"{domain}.enable", session=sid)
            dt.send("Emulation.setDeviceMetricsOverride",
                    {"width": width, "height": 1000, "deviceScaleFactor": 1, "mobile": False}, session=sid)
            url = path.resolve().as_uri()
            dt.send("Page.navigate", {"url": url}, session=sid)
            dt.wait_for("Page.loadEventFired")
            dt.drain(1.0)  # late requests or messages
            values = dt.send("Runtime.evaluate", {"expression": """JSON.stringify({
                dom: document.documentElement.outerHTML,
                text: document.body.innerText,
                ids: Object.fromEntries(['gamma', 'hinf-z1w2', 'hinf-z1w1', 'passivity-verdict', 'sampled-margin',
                    'continuous-verdict', 'problem-hash', 'controller-hash', 'lowest-rate']
                    .map(i => [i, document.getElementById(i) ? document.getElementById(i).textContent.trim() : null])),
                svgs: document.querySelectorAll('svg').length,
                scripts: document.scripts.length,
                height: document.documentElement.scrollHeight})""", "returnByValue": True}, session=sid)
            page = json.loads(values["result"]["value"])
            shot = dt.send("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True}, session=sid)
            page["screenshot"] = base64.b64decode(shot["data"])
        finally:
            dt.close()
    events = dt.events
    page["requests"] = [e["params"]["request"]["url"] for e in events if e.get("method") == "Network.requestWillBeSent"]
    page["failed"] = [e["params"] for e in events if e.get("method") == "Network.loadingFailed"]
    page["console"] = [e["params"] for e in events if e.get("method") == "Runtime.consoleAPICalled"]
    page["exceptions"] = [e["params"] for e in events if e.get("method") == "Runtime.exceptionThrown"]
    page["log"] = [e["params"]["entry"] for e in events if e.get("method") == "Log.entryAdded"]
    page["url"] = path.resolve().as_uri()
    return page


def _problems(page: dict) -> list[str]:
    """Console errors and warnings, uncaught exceptions, browser log errors, requests leaving the file."""
    out = [f"request {u}" for u in page["requests"] if u != page["url"]]
    out += [f"failed load {f.get('errorText')}" for f in page["failed"]]
    out += [f"console.{c['type']}" for c in page["console"] if c["type"] in ("error", "warning", "assert")]
    out += ["exception " + e["exceptionDetails"].get("text", "") for e in page["exceptions"]]
    out += [f"log {e['level']}: {e['text']}" for e in page["log"] if e["level"] in ("error", "warning")]
    return out


@pytest.fixture(scope="module")
def paper_report(tmp_path_factory):
    cfg = load_config(EXAMPLES / "paper.toml")
    rep = build_report(cfg)
    path = write_report(rep, tmp_path_factory.mktemp("report") / "report.html")
    return rep, path


@pytest.mark.slow
def test_report_is_self_contained(paper_report):
    rep, path = paper_report
    html = path.read_text(encoding="utf-8")
    assert html == rep.html and html.startswith("<!DOCTYPE html>")
    # No network reference, no script, no external style or image; figures inline as SVG.
    assert "<script" not in html.lower()
    for pattern in (r"""\b(?:src|href)\s*=\s*["'](?!#)""", r"url\((?!#)", r"@import", r"<link\b", r"<img\b", r"<iframe\b"):
        assert not re.search(pattern, html, re.I), pattern
    assert html.count("<svg") >= 3 and "<?xml" not in html and "<!DOCTYPE svg" not in html


@pytest.mark.slow
def test_report_content(paper_report):
    rep, path = paper_report
    html = rep.html
    d = rep.deployed.rate_design.design
    for section in ("Problem", "Assumption checks", "Design", "Certificates and tolerances", "Theorem 2",
                    "Passivity of the closed-loop admittance", "Simulation (Section IV)", "Sampled-data passivity"):
        assert section in html, section
    for c in d.checks:
        assert c.name.replace(">", "&gt;") in html
    for name in d.theorem2.as_dict():
        assert name.replace(">", "&gt;") in html or name in html
    for t in tolerances():
        assert t["name"] in html
    assert f"{d.robust.gamma:.6g}" in html and f"{d.feedforward.hinf_z1w2:.10g}" in html
    assert rep.deployed.problem_sha256 in html and rep.deployed.controller_sha256 in html
    assert f"{rep.lowest_passive_rate:.4g} Hz" in html
    for m in rep.simulation.metrics.values():
        assert f"{m['rms_position_after']:.4g}" in html


@pytest.mark.slow
def test_design_export_and_report_agree_on_the_problem_hash(paper_report, capsys, tmp_path):
    """Issue 21 section 2: one problem, one hash, whichever command wrote it (the paper's problem)."""
    from admittance.provenance import problem_hash

    rep, path = paper_report
    expected = problem_hash(load_config(EXAMPLES / "paper.toml").problem)
    assert main(["design", "--json"]) == 0
    designed = json.loads(capsys.readouterr().out)["provenance"]["problem_sha256"]
    assert main(["export", "--rate", "1000", "--out", str(tmp_path / "json"), "--format", "json"]) == 0
    exported = json.loads((tmp_path / "json" / "admittance_controller.json").read_text())["problem_sha256"]
    assert main(["export", "--rate", "1000", "--out", str(tmp_path / "c")]) == 0
    header = re.search(r"Problem SHA-256:\s*([0-9a-f]{64})", (tmp_path / "c" / "admittance_controller.h").read_text())
    reported = re.search(r'id="problem-hash">([0-9a-f]{64})<', path.read_text(encoding="utf-8"))
    capsys.readouterr()
    assert header and reported
    assert designed == exported == header.group(1) == reported.group(1) == expected


def test_report_tolerances_are_documented():
    rows = tolerances()
    names = {r["name"] for r in rows}
    assert {"THEOREM2_RTOL", "RESIDUAL_TOL", "GRID_POINTS"} <= names
    assert all(r["why"] for r in rows)


def test_missing_jinja2_is_a_clear_error(monkeypatch, capsys, tmp_path):
    import builtins

    real = builtins.__import__

    def no_jinja(name, *args, **kwargs):
        if name == "jinja2" or name.startswith("jinja2."):
            raise ImportError("No module named 'jinja2'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_jinja)
    code = main(["report", "--out", str(tmp_path / "r.html")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error:") and "admittance[report]" in err
    assert not (tmp_path / "r.html").exists()


def test_cli_report_bad_out(capsys, tmp_path):
    assert main(["report", "--out", str(tmp_path / "r.pdf")]) == 2
    assert "--out" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------
# A real browser.
# ------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_browser_harness_sees_errors_and_requests(chromium, tmp_path):
    """The checks below can fail: a page with a console error, an exception and a remote image is caught."""
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><html><body><p>x</p><img src='http://192.0.2.1/x.png'>"
                   "<script>console.error('boom'); throw new Error('bad');</script></body></html>")
    page = open_page(chromium, bad)
    problems = _problems(page)
    assert any(p.startswith("request http://192.0.2.1") for p in problems)
    assert "console.error" in problems
    assert any(p.startswith("exception") for p in problems)


@pytest.mark.slow
def test_report_in_chromium(chromium, paper_report, tmp_path):
    from PIL import Image

    rep, path = paper_report
    page = open_page(chromium, path)
    assert _problems(page) == []
    assert page["requests"] == [page["url"]]  # the page itself, nothing else
    assert page["scripts"] == 0 and page["svgs"] >= 3
    d = rep.deployed.rate_design.design
    ids = page["ids"]
    assert ids["gamma"] == f"{d.robust.gamma:.6g}"
    assert float(ids["hinf-z1w2"]) == pytest.approx(d.feedforward.hinf_z1w2, rel=1e-9)
    sp = rep.deployed.rate_design.sampled
    assert ids["passivity-verdict"].startswith("passive") == sp.passive
    assert float(ids["sampled-margin"]) == pytest.approx(sp.margin, rel=1e-2, abs=0)
    assert ids["controller-hash"] == rep.deployed.controller_sha256
    assert "Theorem 2" in page["text"] and "Fig. 6" in page["text"] and "Fig. 7" in page["text"]
    # The screenshot is the whole page and not blank: many colours, a good share of ink.
    img = Image.open(io.BytesIO(page["screenshot"])).convert("RGB")
    px = np.asarray(img)
    assert img.size[0] == 1200 and img.size[1] >= 0.9 * page["height"] > 3000
    ink = (px.min(axis=2) < 200).mean()
    colours = len(np.unique(px.reshape(-1, 3)[:: 37], axis=0))
    assert ink > 0.03 and colours > 50, (ink, colours)
    out = Path(os.environ.get("ADMITTANCE_SCREENSHOT_DIR", tmp_path))
    out.mkdir(parents=True, exist_ok=True)
    img.save(out / "report_screenshot.png")


@pytest.mark.slow
def test_paper_report_reads_as_a_report(paper_report):
    """Issue 24 item 5: tolerances in an appendix in plain words (no raw reStructuredText), z1 as the plant has it."""
    rep, _ = paper_report
    html = rep.html
    assert "``" not in html and not re.search(r":(func|data|class|mod|meth|attr):`", html)
    assert html.index('id="tolerances"') > html.index('id="sampled"')  # an appendix, after the deployment
    assert 'id="z1-form">z1 = C1 (x − x_d) + D13 u<' in html and 'id="C1d"' not in html  # same sizes, C1d = C1
    assert 'id="robot"' not in html


@pytest.fixture(scope="module")
def arm_report():
    pytest.importorskip("pinocchio")
    return build_report(load_config(EXAMPLES / "planar_arm.toml"))


@pytest.mark.slow
def test_robot_report_has_the_robot_and_its_simulation(arm_report):
    """The planar arm: robot section (pose, g(q0), frame, axes), C1d for a 6-state plant and a 4-state desired
    model, the nonlinear simulation with the deployed controller, enough digits for the rate's change."""
    rep = arm_report
    html = rep.html
    setup = rep.deployed.rate_design.design.problem.metadata["robot"]
    lin = setup.linearization
    assert 'id="robot-frame">tool<' in html and 'id="robot-axes">x, z<' in html
    for j, q, g in zip(lin.joint_names, lin.pose, lin.gravity_torque):
        assert f"<td>{j}</td>" in html and f"{q:.6g} rad" in html and f"{g:.6g} N·m" in html
    assert 'id="z1-form">z1 = C1 x − C1d x_d + D13 u<' in html and 'id="C1d"' in html
    assert "No simulation" not in html and 'id="robot-simulation"' in html
    sim = rep.robot_simulation
    assert sim is not None and sim.scenario.payload_inertia
    for m in sim.metrics.values():
        assert f"{m['rms_position_after']:.4g}" in html
    assert html.count("<svg") >= 3  # passivity, robot motion, Bode
    # The rate's change of ||T_z1w2|| shown with the digits that differ (not "1.57747 -> 1.57747").
    before, after = re.search(r"\|\|T_z1w2\|\|_inf ([0-9.]+) -&gt; ([0-9.]+)", html).groups()
    assert before != after
    assert "failed (the KYP program" not in html
