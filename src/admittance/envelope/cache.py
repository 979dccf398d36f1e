"""A disk cache of box certificates (:func:`~admittance.envelope.coverage.box_stability`), keyed by every input.

Certifying a large environment box takes minutes (the paper's full box of issue #23 on its worst
vertex plant: about 42,000 cells), and every command that deploys an envelope design (``design``,
``export``, ``simulate``, ``report``, ``envelope``) verifies the same box on the same controller. The
certificate is a deterministic function of its inputs, so it is stored once and read back: the key is
a SHA-256 of

* the plant's matrices and the deployed controller's (their exact bytes), the deployment, the box and
  the cell budget;
* the code that computes it (the bytes of every module of the package) and the numerical libraries'
  versions and ``OPENBLAS_CORETYPE`` (another rounding may decide a cell differently: the three-way
  verdict is per machine and per kernel, as everywhere in the toolkit).

Any change of any of these is a different key; nothing is ever reused across them. The cache lives in
``$ADMITTANCE_CACHE`` (a directory), else ``$XDG_CACHE_HOME/admittance``, else ``~/.cache/admittance``;
``ADMITTANCE_CACHE=off`` turns it off. Entries are written atomically (a temporary file renamed); an
unreadable or malformed entry is ignored and recomputed; a directory that cannot be written leaves the
computation uncached.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

__all__ = ["cache_directory", "cached", "code_fingerprint", "CACHE_ENV"]

#: The environment variable naming the cache directory (``off``: no cache).
CACHE_ENV = "ADMITTANCE_CACHE"
_FORMAT = 1  # the entries' layout


def cache_directory() -> Path | None:
    """The cache directory, or ``None`` when the cache is off (``ADMITTANCE_CACHE=off``)."""
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in ("off", "0", "no", "false", "") else Path(value)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "admittance"


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of the package's modules (their paths and bytes) and the numerical libraries' versions."""
    import scipy

    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    h.update(f"numpy {np.__version__} scipy {scipy.__version__} python {sys.version_info[:3]} "
             f"coretype {os.environ.get('OPENBLAS_CORETYPE', '')}".encode())
    return h.hexdigest()


def _feed(h: Any, value: Any) -> None:
    """Add ``value`` to the hash ``h``: arrays by dtype, shape and bytes; containers element by element."""
    if isinstance(value, np.ndarray) or isinstance(value, np.generic):
        a = np.ascontiguousarray(value)
        h.update(f"array {a.dtype.str} {a.shape}".encode())
        h.update(a.tobytes())
    elif isinstance(value, (list, tuple)):
        h.update(f"seq {len(value)}".encode())
        for v in value:
            _feed(h, v)
    elif isinstance(value, dict):
        h.update(f"dict {len(value)}".encode())
        for k in sorted(value):
            h.update(str(k).encode())
            _feed(h, value[k])
    elif value is None or isinstance(value, (bool, int, float, str)):
        h.update(f"{type(value).__name__} {value!r}".encode())
    else:
        raise TypeError(f"cannot key the cache on a {type(value).__name__}")


def cached(kind: str, parts: Any, compute: Callable[[], Any], encode: Callable[[Any], dict[str, Any]],
           decode: Callable[[dict[str, Any]], Any]) -> Any:
    """``compute()``, or its stored result for the same ``kind``, ``parts`` and code.

    Parameters
    ----------
    kind
        What is stored (a file-name prefix).
    parts
        Every input the result depends on (arrays, numbers, strings, containers of them).
    compute
        Computes the result.
    encode, decode
        The result to and from a JSON object.

    Returns
    -------
    object
        The result (computed or read back).
    """
    directory = cache_directory()
    if directory is None:
        return compute()
    h = hashlib.sha256()
    h.update(f"{kind} format {_FORMAT} code {code_fingerprint()}".encode())
    _feed(h, parts)
    path = directory / f"{kind}-{h.hexdigest()}.json"
    try:
        stored = json.loads(path.read_text(encoding="utf-8"))
        if stored.get("format") == _FORMAT:
            return decode(stored["value"])
    except (OSError, ValueError, KeyError, TypeError):
        pass  # absent or unusable: compute it
    result = compute()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{kind}-", suffix=".json", dir=directory)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump({"format": _FORMAT, "kind": kind, "value": encode(result)}, f)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:
        pass  # a read-only or full disk: the result stands, uncached
    return result
