"""What a sweep's output directory holds for a resume: ``sweep.json`` (the manifest), the rows kept, the lock.

``sweep.json`` records what the sweep is (mode, the cases' and the task spec's fingerprints, the
columns); a resume of a different sweep is refused (:func:`open_manifest`), and so is a
``results.csv`` line that is not a row of this sweep (:func:`check_resumed`). While a sweep runs
its directory is locked (:class:`OutLock`): a second sweep into it is refused at once.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from pathlib import Path
from typing import Any, Sequence

from ..exceptions import InvalidInputError
from ..output import write_atomic
from .cases import CaseSet
from .table import records

__all__ = ["MANIFEST", "RESULTS", "fingerprint", "manifest", "open_manifest", "check_resumed", "check_out", "kept",
           "OutLock"]

#: The manifest's file name in the output directory.
MANIFEST = "sweep.json"
#: The rows' file name in the output directory.
RESULTS = "results.csv"
#: The manifest's keys that must agree for a resume (the others are information).
_SAME_SWEEP = ("mode", "cases", "spec", "columns")


def fingerprint(obj: Any) -> str:
    """SHA-256 of ``obj``'s pickle (protocol 4): the identity of a task spec for the manifest and the worker cache.

    Parameters
    ----------
    obj
        A picklable value.
    """
    return hashlib.sha256(pickle.dumps(obj, protocol=4)).hexdigest()


def manifest(cfg: Any, cases: CaseSet, mode: str, token: str, header: Sequence[str],
             default_rate: float) -> dict[str, Any]:
    """The content of ``sweep.json``.

    Parameters
    ----------
    cfg
        The sweep's :class:`~admittance.config.DesignConfig` (its ``source`` is recorded).
    cases
        The cases.
    mode
        The mode's name.
    token
        The task spec's fingerprint.
    header
        The columns of ``results.csv``.
    default_rate
        Sampling rate [Hz] of a case that sets none.
    """
    return {"mode": str(mode), "cases": cases.fingerprint(), "spec": token, "columns": list(header),
            "count": len(cases), "config": cfg.source, "cases_source": cases.source,
            "default_rate": default_rate, "settings": cases.settings.to_dict()}


def open_manifest(out: Path, content: dict[str, Any], resume: bool) -> Path:
    """Write ``sweep.json`` for a new sweep, or check that a resumed one is the same sweep.

    Parameters
    ----------
    out
        The output directory.
    content
        This sweep's manifest (:func:`manifest`).
    resume
        Check the manifest in ``out`` instead of writing one.

    Returns
    -------
    Path
        The manifest's path.

    Raises
    ------
    InvalidInputError
        The manifest cannot be read, or it is another sweep's (its mode, cases, spec or columns differ).
    """
    path = out / MANIFEST
    if resume:
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise InvalidInputError(f"cannot read {path}: {exc}") from None
        for key in _SAME_SWEEP:
            if old.get(key) != content[key]:
                raise InvalidInputError(f"{out} holds another sweep (its {key} differs); resume it with the same "
                                        "config, cases and options, or choose another --out")
    else:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InvalidInputError(f"output directory {out} cannot be created: {exc.strerror or exc}") from None
        write_atomic(path, json.dumps(content, indent=2) + "\n")
    return path


def check_resumed(path: Path, header: Sequence[str], cases: CaseSet) -> list[dict[str, Any]]:
    """The rows already in ``path`` of a resumed sweep, each checked against the sweep's cases.

    Every row must be a case of the sweep, once, with that case's parameters (a line of another
    sweep, a hand-edited or a duplicated line is refused with its line number: resuming would keep it).

    Parameters
    ----------
    path
        ``results.csv`` of the sweep (missing: no rows).
    header
        Its columns (:func:`~admittance.sweep.table.columns`).
    cases
        The sweep's cases.

    Raises
    ------
    InvalidInputError
        A line that is not a row of this sweep, naming its line number.
    """
    by_id = {c.case_id: c for c in cases.cases}
    seen: dict[Any, int] = {}
    rows = []
    for line, r in records(path, header):
        cid = r.get("case_id")
        case = by_id.get(cid) if isinstance(cid, str) else None
        if case is None:
            raise InvalidInputError(f"{path} line {line}: case_id {cid!r} is not a case of this sweep; the file was "
                                    "changed by something other than this sweep (remove that line or choose another --out)")
        if cid in seen:
            raise InvalidInputError(f"{path} line {line}: case {cid} is already on line {seen[cid]}; a case is written "
                                    "once (remove one of the lines or choose another --out)")
        for name, value in case.params.items():
            if not (isinstance(r.get(name), float) and r[name] == float(value)):
                raise InvalidInputError(f"{path} line {line}: case {cid} has {name} = {r.get(name)!r} where this sweep "
                                        f"has {float(value)!r} (remove that line or choose another --out)")
        seen[cid] = line
        rows.append(r)
    return rows


def check_out(out: Path, resume: bool) -> None:
    """Refuse an ``out`` that holds a sweep (without ``resume``) or none (with it).

    Parameters
    ----------
    out
        The output directory.
    resume
        Whether the sweep continues the one in ``out``.
    """
    if not resume and ((out / RESULTS).exists() or (out / MANIFEST).exists()):
        raise InvalidInputError(f"{out} already holds a sweep; pass --resume to continue it or choose another --out")
    if resume and not (out / MANIFEST).exists():
        raise InvalidInputError(f"nothing to resume in {out}: no sweep.json (start the sweep without --resume)")


def kept(out: Path, total: int) -> str | None:
    """What an interrupted sweep leaves in ``out`` for ``--resume`` (``None``: nothing of this sweep).

    Parameters
    ----------
    out
        The output directory.
    total
        Number of cases of the sweep.
    """
    path = out / RESULTS
    if not (out / MANIFEST).exists():
        return None
    try:
        with open(path, "rb") as fh:
            n = max(0, sum(1 for line in fh if line.endswith(b"\n")) - 1)
    except OSError:
        n = 0
    return (f"{n} of {total} case rows kept in {path}; run the same command with --resume to compute the "
            "others")


class OutLock:
    """An exclusive lock on the output directory for the whole sweep (``flock`` on the directory itself).

    A second sweep into the same directory, started while one runs, is refused at once instead of
    writing every row a second time. The lock is the kernel's (no lock file is left behind; it is
    released when the process ends, however it ends). Without ``fcntl`` (Windows) there is no lock.

    Parameters
    ----------
    out
        The output directory.
    create
        Create it if missing (removed again on exit if this run created it and left it empty).
    """

    def __init__(self, out: Path, create: bool) -> None:
        self.out, self.create, self.created = out, create, False
        self.fd: int | None = None

    def __enter__(self) -> "OutLock":
        if self.create and not self.out.is_dir():
            try:
                self.out.mkdir(parents=True)
                self.created = True
            except FileExistsError:
                pass
            except OSError as exc:
                raise InvalidInputError(f"output directory {self.out} cannot be created: {exc.strerror or exc}") from None
        try:
            import fcntl
        except ImportError:
            return self
        try:
            fd = os.open(self.out, os.O_RDONLY)
        except NotADirectoryError:
            raise InvalidInputError(f"--out {self.out} is not a directory") from None
        except OSError as exc:
            raise InvalidInputError(f"output directory {self.out} cannot be opened: {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            self._remove_if_created()
            raise InvalidInputError(f"another sweep is writing into {self.out} now; wait for it to end (then --resume "
                                    "if it was interrupted) or choose another --out") from None
        self.fd = fd  # held until __exit__
        return self

    def _remove_if_created(self) -> None:
        if self.created:
            try:
                self.out.rmdir()  # only if empty
            except OSError:
                pass

    def __exit__(self, *exc: Any) -> None:
        if self.fd is not None:
            os.close(self.fd)  # releases the lock
            self.fd = None
        if exc[0] is not None:
            self._remove_if_created()
