"""Sweeps under abuse (issue 21, section 3): an out another sweep holds, lines no sweep writes, an address where
no Dask scheduler answers, more workers than cores or tasks, a full disk while the figures are written."""


import errno
import os
import time
from pathlib import Path

import pytest

from admittance.cli import main
from admittance.sweep.table import read_rows


def _one_error(code, err, match):
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and match in err, err


def test_a_sweep_into_an_out_another_sweep_holds_is_refused(tmp_path, capsys):
    fcntl = pytest.importorskip("fcntl")
    out = tmp_path / "o"
    out.mkdir()
    fd = os.open(out, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # what a running sweep holds on its directory
    try:
        for extra in ([], ["--resume"]):
            (out / "sweep.json").write_text("{}") if extra else None
            code = main(["sweep", "--grid", "payload=0,1", "--workers", "1", "--out", str(out), *extra])
            _one_error(code, capsys.readouterr().err, f"another sweep is writing into {out} now")
    finally:
        os.close(fd)
    assert sorted(p.name for p in out.iterdir()) == ["sweep.json"]  # nothing written next to the other sweep


def test_a_line_no_sweep_writes_is_refused_with_its_line_number(tmp_path):
    from admittance.exceptions import InvalidInputError

    f = tmp_path / "results.csv"
    f.write_text("case_id,payload,error\nc00000,0.0,\nthis is not a row\nc00001,1.0,\n")
    with pytest.raises(InvalidInputError, match=r"results.csv line 3: 1 fields where the header has 3 "
                                                r"\('this is not a row'\)"):
        read_rows(f)
    f.write_text('case_id,payload,error\nc00000,0.0,\n"c00001,1.0,\n')  # an unterminated quote
    with pytest.raises(InvalidInputError, match="results.csv line 3"):
        read_rows(f)
    f.write_text("case_id,payload,error\nc00000,0.0,\nc000")  # a line cut by an interruption is still dropped
    assert [r["case_id"] for r in read_rows(f)] == ["c00000"] and f.read_text().endswith("c00000,0.0,\n")


class _FakeServer:
    """A loopback TCP server that greets with ``banner`` (None: says nothing, as an HTTP server)."""

    def __init__(self, banner):
        import socket
        import threading

        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.banner, self.conns = banner, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(c)
            if self.banner is not None:
                c.sendall(self.banner)

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.mark.parametrize("banner, match", [
    (b"SSH-2.0-OpenSSH_9.6p1 Ubuntu-3ubuntu13\r\n", "speaks another protocol (it sent 'SSH-2.0-'"),
    (None, "a server listens there but sent nothing within 1 s"),  # an HTTP server waits for a request
    (b"", None),  # closes at once
])
def test_a_scheduler_address_where_no_dask_scheduler_answers_is_refused_in_time(monkeypatch, tmp_path, capsys,
                                                                                banner, match):
    pytest.importorskip("distributed")
    import admittance.sweep.dask as dask_backend

    monkeypatch.setattr(dask_backend, "CONNECT_TIMEOUT", 1.0)
    server = _FakeServer(None if banner == b"" else banner)
    try:
        if banner == b"":  # a server that accepts and hangs up
            import threading

            def hang_up():
                while not server.conns:
                    time.sleep(0.01)
                server.conns[0].close()
            threading.Thread(target=hang_up, daemon=True).start()
            match = "closed the connection without the handshake"
        t0 = time.monotonic()
        code = main(["sweep", "--grid", "payload=0", "--scheduler", server.address, "--out", str(tmp_path / "o")])
        took = time.monotonic() - t0
    finally:
        server.close()
    _one_error(code, capsys.readouterr().err, match)
    assert took < 30  # the plant checks and the 1 s timeout, not a hang
    assert not (tmp_path / "o").exists()


def test_workers_are_capped_at_the_cores_and_the_tasks():
    from admittance.sweep.local import worker_limit

    assert worker_limit(1000, 3, cpus=2) == (2, "--workers 1000 is more than the 2 cores of this machine; using 2")
    assert worker_limit(8, 3, cpus=16) == (3, "--workers 8 is more than the sweep's 3 tasks; using 3")
    assert worker_limit(2, 3, cpus=16) == (2, "")
    assert worker_limit(None, 1, cpus=8) == (1, "")  # the default is capped silently
    assert worker_limit(None, 100, cpus=8) == (8, "")


@pytest.mark.slow
def test_a_garbage_line_in_results_is_refused_on_resume_with_its_line_number(tmp_path, capsys):
    out = tmp_path / "s"
    args = ["sweep", "--grid", "payload=0,1", "--workers", "1", "--out", str(out)]
    assert main(args) == 0
    capsys.readouterr()
    results = out / "results.csv"
    good = results.read_text()
    lines = good.splitlines(keepends=True)
    header_fields = lines[0].count(",") + 1
    for bad, match in [
        ("garbage\n", f"results.csv line 4: 1 fields where the header has {header_fields}"),
        (lines[1], "results.csv line 4: case c00000 is already on line 2"),
        (lines[1].replace("c00000", "c00099", 1), "results.csv line 4: case_id 'c00099' is not a case of this sweep"),
        (lines[1].replace("c00000,0,", "c00001,1,", 1), None),  # a case with another case's parameters
    ]:
        results.write_text(lines[0] + lines[1] + "".join(lines[2:]) + bad if match else lines[0] + bad)
        code = main(args + ["--resume"])
        err = capsys.readouterr().err
        _one_error(code, err, match or "results.csv line 2: case c00001 has payload = 0.0 where this sweep has 1.0")
    results.write_text(good)
    assert main(args + ["--resume", "--json"]) == 0


@pytest.mark.slow
def test_a_full_disk_while_the_figures_are_written_is_one_error_and_no_temporary_file(tmp_path, capsys,
                                                                                       monkeypatch):
    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc to tell which file is being synced")
    import admittance.output as output

    real_fsync = output.os.fsync

    def full(fd):
        if "figures" in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_fsync(fd)

    monkeypatch.setattr(output.os, "fsync", full)
    out = tmp_path / "s"
    code = main(["sweep", "--grid", "payload=0,1", "--grid", "damping_scale=0.5,1", "--workers", "2",
                 "--out", str(out)])
    err = capsys.readouterr().err
    _one_error(code, err, ".png: No space left on device")
    assert f"cannot write {out / 'figures'}/" in err, err  # the first figure written names itself
    assert [p.name for p in (out / "figures").iterdir()] == []  # no temporary file, no half figure
    assert len(read_rows(out / "results.csv")) == 4  # the rows stay (a --resume redraws)

