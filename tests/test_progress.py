"""Progress of long work: the CLI shows the current step on a terminal's stderr, and nothing otherwise.

The status line appears after ``admittance._progress.DELAY`` seconds; the children below set it to 0 so
that the paper's design (0.2 s) is "long" and the tests stay fast.
"""

import os
import pty
import re
import select
import subprocess
import sys

import pytest

from admittance import design
from admittance.examples import paper

_CHILD = ("import sys, admittance._progress as p; p.DELAY = 0.0; from admittance.cli import main; "
          "sys.exit(main(sys.argv[1:]))")

STEPS = ["assumption checks", "nominal H2 gains (13)", "feed-forward gains (14)", "robustification Q (Theorem 1)",
         "controller (11) and Theorem 2 checks", "exact passivity of the admittance T_z2w2"]


def test_design_reports_each_step_in_order():
    seen = []
    d = design(paper(), progress=seen.append)
    assert seen == STEPS
    assert d.admittance_passivity.passive


def _run_with_terminal_stderr(args, timeout=240):
    """Run the CLI child with stderr on a pseudo-terminal; return (exit code, stdout, what the terminal got)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, *args], stdout=subprocess.PIPE, stderr=slave,
                            stdin=subprocess.DEVNULL, env={**os.environ, "TERM": "xterm", "COLUMNS": "120"})
    os.close(slave)
    chunks = []
    while True:
        ready, _, _ = select.select([master], [], [], timeout)
        if not ready:
            proc.kill()
            pytest.fail("the CLI child wrote nothing for too long")
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    out = proc.stdout.read().decode()
    code = proc.wait(timeout=timeout)
    os.close(master)
    # Without the terminal's control sequences (colours, cursor moves), what a person reads.
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", b"".join(chunks).decode(errors="replace"))
    return code, out, text


def test_terminal_shows_the_current_step():
    code, out, term = _run_with_terminal_stderr(["design"])
    assert code == 0, term
    assert "design:" in term and any(s in term for s in STEPS), term
    assert "Assumption checks" in out  # the report itself still goes to stdout


def test_json_shows_no_progress_even_on_a_terminal():
    code, out, term = _run_with_terminal_stderr(["design", "--json"])
    assert code == 0, term
    assert term.strip() == ""
    assert out.lstrip().startswith("{")


def test_no_progress_when_stderr_is_not_a_terminal():
    proc = subprocess.run([sys.executable, "-c", _CHILD, "design"], capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert "Assumption checks" in proc.stdout


def test_error_after_progress_is_one_line():
    # The status line is erased before the error line: nothing else on the terminal but that line.
    code, _, term = _run_with_terminal_stderr(["design", "--gamma", "1"])
    assert code == 2
    lines = [ln for ln in term.replace("\r", "\n").splitlines() if ln.strip().startswith("error:")]
    assert len(lines) == 1, term
