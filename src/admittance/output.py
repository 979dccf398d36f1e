"""Writing results: atomic, through symlinks, never replacing what is not a regular file.

:func:`write_atomic` writes a file through a temporary file in the target's
directory and a rename, so a reader never sees a half-written file. It writes
*to* what the user named: a symlink is resolved to its target (the link stays),
an existing file keeps its permission bits (and, as root, its owner), and
anything that is not a regular file or a new path (a device such as
``/dev/full``, a FIFO, a directory, an empty path) is refused with one line
instead of being replaced by a regular file.

:func:`staged_directory` writes a set of files into a temporary folder inside
the output directory and moves them in when all are written; on an error, an
interrupt (SIGINT) or a termination (SIGTERM, turned into :class:`Interrupted`
by :func:`interrupts_as_exceptions`) the folder is removed, and so is the
output directory if this run created it and left it empty.

CSV columns are named by one scheme, :func:`csv_column`: ``signal [unit]`` for a single
channel, ``signal_channel [unit]`` for a named one (an axis ``x`` ... ``rz`` or a joint's
URDF name: ``p_x [m]``, ``w2_x [N]``, ``tau_elbow [N·m]``), ``signal[i] [unit]`` for an
unnamed one; ``[unspecified]`` where the model has no units (a raw state-space model).

Every ``OSError`` while writing (a full disk, a read-only file system) is an
:class:`~admittance.exceptions.OutputError`: one ``error:`` line and exit
code 2 in the CLI.
"""

from __future__ import annotations

import os
import shutil
import signal
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from .exceptions import InvalidInputError, OutputError

__all__ = ["csv_column", "new_file_mode", "Interrupted", "write_atomic", "check_output_file", "output_path", "prepare_directory", "remove_created",
           "staged_directory", "interrupts_as_exceptions"]


def new_file_mode() -> int:
    """The mode ``open()`` would give a new file: ``0o666 & ~umask``.

    The umask is read from ``/proc/self/status`` where there is one (Linux): setting it to read it
    (``os.umask``) would change it for a moment for every thread of the process, and a file another
    thread (a sweep's writer, a progress display) created in that moment would get mode 0666.

    Returns
    -------
    int
    """
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def csv_column(signal: str, unit: str, channel: str | int | None = None) -> str:
    """A CSV column name by the package's one scheme (module docstring).

    Parameters
    ----------
    signal
        The signal (``"p"``, ``"w2"``, ``"theta"``).
    unit
        Its unit (``""``: unknown, written ``unspecified``).
    channel
        The channel's name (an axis or a joint), its index (unnamed), or ``None`` (a single channel).

    Returns
    -------
    str

    Examples
    --------
    >>> csv_column("p", "m", "x"), csv_column("tau", "N·m", 1), csv_column("time", "s")
    ('p_x [m]', 'tau[1] [N·m]', 'time [s]')
    """
    name = signal if channel is None else f"{signal}[{channel}]" if isinstance(channel, int) else f"{signal}_{channel}"
    return f"{name} [{unit or 'unspecified'}]"


class Interrupted(BaseException):
    """A termination signal (SIGTERM, SIGHUP) received while working, raised so that clean-up runs.

    A :class:`BaseException`, like :class:`KeyboardInterrupt`, so that no
    ``except Exception`` swallows it.

    Parameters
    ----------
    signum
        The signal number.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def output_path(value: str | os.PathLike[str], what: str) -> Path:
    """An output path from the user, refusing the empty one (``Path("")`` would mean ``"."``).

    Parameters
    ----------
    value
        The path as given.
    what
        Its name in the message (``"--save"``, ``"--out"``).

    Returns
    -------
    Path
    """
    text = os.fspath(value)
    if not text.strip():
        raise InvalidInputError(f"{what} needs a path; found an empty string")
    return Path(text)


def _error(path: Path, exc: OSError) -> OutputError:
    return OutputError(f"cannot write {path}: {exc.strerror or exc}")


def _target(given: Path) -> tuple[Path, os.stat_result | None]:
    """The file a write to ``given`` goes to (symlinks resolved), with its status (``None``: new)."""
    target = Path(os.path.realpath(given))
    try:
        st: os.stat_result | None = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise _error(given, exc) from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        shown = f"{given} (-> {target})" if target != Path(os.path.abspath(given)) else f"{given}"
        raise InvalidInputError(
            f"refusing to write {shown}: it is {kind}, not a regular file; give a new path or a regular file"
        )
    if st is None and not target.parent.is_dir():
        raise OutputError(f"cannot write {given}: no such directory {target.parent}")
    return target, st


def check_output_file(path: str | os.PathLike[str], what: str) -> Path:
    """Check, before any work, that :func:`write_atomic` can write ``path``; returns it.

    Parameters
    ----------
    path
        As given by the user.
    what
        Its name in messages (``"--save"``).

    Returns
    -------
    Path

    Raises
    ------
    InvalidInputError
        Empty, or an existing non-regular file.
    OutputError
        Its directory does not exist.
    """
    given = output_path(path, what)
    _target(given)
    return given


def write_atomic(path: str | os.PathLike[str], text: str | bytes) -> Path:
    """Write ``text`` to ``path`` atomically, through symlinks, keeping an existing file's mode.

    Parameters
    ----------
    path
        A regular file (replaced), a new path (created with the usual
        permissions, ``0666 & ~umask``) or a symlink to either (its target is written).
    text
        The contents: a string (written as UTF-8) or bytes (written as they are).

    Returns
    -------
    Path
        The file actually written (the symlink's target for a symlink).

    Raises
    ------
    InvalidInputError
        If ``path`` is empty, or exists and is not a regular file (a directory,
        a device, a FIFO, a socket).
    OutputError
        If writing fails (no space left, permission denied, no such directory).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> write_atomic(d / "a.json", "{}\\n").read_text()
    '{}\\n'
    """
    given = output_path(path, "output file")
    target, st = _target(given)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    except OSError as exc:
        raise _error(given, exc) from None
    try:
        data = text if isinstance(text, bytes) else text.encode("utf-8")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if st is not None:
            os.chmod(tmp, stat.S_IMODE(st.st_mode))
            if os.geteuid() == 0 and (st.st_uid, st.st_gid) != (os.getuid(), os.getgid()):
                os.chown(tmp, st.st_uid, st.st_gid)
        else:
            os.chmod(tmp, new_file_mode())  # mkstemp creates 0600; give a new file the usual permissions
        os.replace(tmp, target)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise _error(given, exc) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def prepare_directory(out: str | os.PathLike[str], created: list[Path]) -> Path:
    """Create the output directory (recording it in ``created`` if new) and check that it is writable.

    Parameters
    ----------
    out
        The directory (``""`` is refused).
    created
        Directories created by this run; :func:`remove_created` removes them again if left empty.

    Returns
    -------
    Path
    """
    path = output_path(out, "--out")
    try:
        missing = []
        p = path
        while not p.exists() and p != p.parent:
            missing.append(p)
            p = p.parent
        path.mkdir(parents=True, exist_ok=True)
        created.extend(reversed(missing))
        probe = tempfile.NamedTemporaryFile(dir=path, prefix=".write-test-", delete=True)
        probe.close()
    except FileExistsError:
        raise InvalidInputError(f"output directory {path} exists and is not a directory") from None
    except OSError as exc:
        raise InvalidInputError(f"output directory {path} cannot be written: {exc.strerror or exc}") from None
    return path


def remove_created(created: list[Path]) -> None:
    """Remove the directories this run created, deepest first, where they are empty.

    Parameters
    ----------
    created
        As filled by :func:`prepare_directory`; emptied.
    """
    for d in sorted(created, key=lambda p: len(p.parts), reverse=True):
        try:
            d.rmdir()  # only if empty
        except OSError:
            pass
    created.clear()


def staged_directory(out: Path, writer: Callable[[Path], list[Path]]) -> list[Path]:
    """Run ``writer(tmpdir)`` and move its files into ``out``: all of them, or none.

    Parameters
    ----------
    out
        The output directory (existing).
    writer
        Writes its files into the directory it is given and returns their paths.

    Returns
    -------
    list of Path
        The files in ``out``.

    Raises
    ------
    OutputError
        If a file cannot be written or moved (the temporary folder is removed).
    """
    try:
        tmp = Path(tempfile.mkdtemp(prefix=".admittance-", dir=out))
    except OSError as exc:
        raise _error(out, exc) from None
    try:
        files = writer(tmp)
        final = []
        for f in files:
            target = out / f.name
            os.replace(f, target)
            final.append(target)
        return final
    except OSError as exc:
        raise OutputError(f"cannot write into {out}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@contextmanager
def interrupts_as_exceptions() -> Iterator[None]:
    """Turn SIGTERM and SIGHUP into :class:`Interrupted` (SIGINT is already :class:`KeyboardInterrupt`).

    Inside the block, ``finally`` clauses and context managers run on those
    signals, so temporary files are removed. The previous handlers are restored
    on exit. Outside the main thread (where handlers cannot be set) it does nothing.
    """
    def handler(signum: int, frame: object) -> None:
        raise Interrupted(signum)

    previous = {}
    try:
        for sig in (signal.SIGTERM, signal.SIGHUP):
            previous[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
