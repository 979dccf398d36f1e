"""Sweep cases: a grid, a seeded random sample or an explicit list, validated before any work.

A *case* is a set of named parameters of the operating point and of the uncertain plant
(:data:`~admittance.parameters.PARAMETERS`, shared with the envelope's declared uncertainty); every parameter not given keeps its nominal value. A
:class:`CaseSet` holds the cases in a fixed order with stable identifiers (``c00000``, ...), so
that a sweep can be resumed and its rows compared wherever they were computed. A grid also
keeps its axes and each case's grid index, from which the design mode finds each case's
neighbours.

Cases come from

* :func:`grid_cases` — the Cartesian product of axes (``--grid payload=-1:1:5``);
* :func:`random_cases` — a seeded sample of ranges (uniform, log-uniform, or a choice from a list);
* :func:`read_cases` — a file: CSV (a header of parameter names, one case per row, an optional
  ``case_id`` column) or TOML (``[[case]]`` tables, or one ``[grid]`` or ``[random]`` table, and an
  optional ``[settings]`` table with the payload geometry, see :class:`SweepSettings`).

Every error is an :class:`~admittance.exceptions.InvalidInputError` (a
:class:`CaseError` for a file, naming the file and the row) raised before a case is run.
"""

from __future__ import annotations

import csv
import difflib
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..exceptions import InvalidInputError
from ..parameters import PARAMETERS, parameter_value, pose_index

__all__ = [
    "PARAMETERS",
    "Case",
    "CaseSet",
    "CaseError",
    "SweepSettings",
    "grid_cases",
    "random_cases",
    "read_cases",
    "parse_axis",
    "check_parameter",
    "pose_index",
    "MAX_CASES",
]

#: Most cases in one sweep. The parent builds and checks every case's plant before any work and keeps
#: every case and row in memory; beyond this a sweep would spend minutes before its first row (a
#: 1,000,000-case grid did, silently). Larger studies: several sweeps (each its own --out) or --random N.
MAX_CASES = 100_000


class CaseError(InvalidInputError):
    """A cases file or a case parameter that does not validate.

    Parameters
    ----------
    message
        What is wrong, where (file, row, column) and what to do.
    """


def check_parameter(name: str, value: Any, where: str = "") -> float:
    """Validate one case parameter: a known name and a finite number in its domain.

    Parameters
    ----------
    name
        Parameter name (a key of :data:`PARAMETERS`).
    value
        Its value.
    where
        Location for the message (``"cases.csv row 3"``).

    Returns
    -------
    float

    Raises
    ------
    CaseError
        Unknown name (with the closest valid one), not a number, non-finite or out of domain.

    Examples
    --------
    >>> check_parameter("payload", "1.5")
    1.5
    """
    try:
        return parameter_value(name, value)
    except InvalidInputError as exc:
        raise CaseError(f"{where}: {exc}" if where else str(exc)) from None


@dataclass(frozen=True)
class SweepSettings:
    """Sweep-wide settings: the geometry that places a payload on the arm.

    The payload is a point mass ``m`` at the tool of a planar serial arm in a vertical plane with
    link lengths ``lever`` and joint angles ``pose`` (from hanging straight down). It adds
    ``m J' J`` to the inertia matrix (``J`` the tool's 2 x k Jacobian) and the gravity stiffness
    ``m g sum_i l_i cos(phi_i) a_i a_i'`` to the stiffness matrix (``phi_i`` the absolute angle of
    link ``i``, ``a_i`` its indicator of joints ``<= i``). For one joint: ``m l²`` and
    ``m g l cos(pose)``.

    Parameters
    ----------
    lever
        Link lengths [m]: one number (every link) or one per joint.
    pose
        Joint angles [rad] at which the payload's gravity is linearized: one number or one per joint.
    gravity
        Gravitational acceleration [m/s²].
    """

    lever: tuple[float, ...] = (0.3,)
    pose: tuple[float, ...] = (0.0,)
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for name in ("lever", "pose"):
            raw = getattr(self, name)
            vals = (raw,) if isinstance(raw, (int, float)) else tuple(raw)
            if not vals:
                raise InvalidInputError(f"settings.{name} must be a number or a non-empty list")
            out = []
            for i, v in enumerate(vals):
                if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                    raise InvalidInputError(f"settings.{name}[{i}] must be a finite number; found {v!r}")
                if name == "lever" and v <= 0:
                    raise InvalidInputError(f"settings.lever[{i}] must be positive; found {v!r}")
                out.append(float(v))
            object.__setattr__(self, name, tuple(out))
        g = self.gravity
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not math.isfinite(g) or g < 0:
            raise InvalidInputError(f"settings.gravity must be a finite number >= 0; found {g!r}")
        object.__setattr__(self, "gravity", float(g))

    def for_joints(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(lever, pose)`` as arrays of length ``k`` (a single number repeated).

        Parameters
        ----------
        k
            Number of joints of the model.
        """
        out = []
        for name in ("lever", "pose"):
            vals = getattr(self, name)
            if len(vals) not in (1, k):
                raise InvalidInputError(
                    f"settings.{name} has {len(vals)} entries; the model has {k} joints (give 1 or {k})")
            out.append(np.broadcast_to(np.array(vals, dtype=float), (k,)).copy())
        return out[0], out[1]

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"lever": list(self.lever), "pose": list(self.pose), "gravity": self.gravity}


@dataclass(frozen=True)
class Case:
    """One case: its identifier, its parameters and, on a grid, its index along each axis.

    Attributes
    ----------
    case_id
        Stable identifier (``c00012``, or the file's ``case_id``).
    params
        Parameter name -> value; absent parameters keep their nominal values.
    grid_index
        Index along each grid axis (in :attr:`CaseSet.axes` order), or ``None``.
    """

    case_id: str
    params: Mapping[str, float]
    grid_index: tuple[int, ...] | None = None


@dataclass(frozen=True)
class CaseSet:
    """An ordered set of cases with the parameters they set.

    Attributes
    ----------
    cases
        The cases, in run order.
    parameters
        Names of the parameters set by at least one case, in column order.
    kind
        ``"grid"``, ``"random"`` or ``"file"``.
    axes
        For a grid: parameter -> its values, in axis order (empty otherwise).
    settings
        Sweep-wide settings (payload geometry).
    source
        Where the cases came from, for the report.
    """

    cases: tuple[Case, ...]
    parameters: tuple[str, ...]
    kind: str
    axes: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    settings: SweepSettings = field(default_factory=SweepSettings)
    source: str = ""

    def __len__(self) -> int:
        return len(self.cases)

    def fingerprint(self) -> str:
        """SHA-256 of the cases and settings: a resumed sweep must have the same one."""
        data = {"cases": [[c.case_id, {k: repr(float(v)) for k, v in sorted(c.params.items())}] for c in self.cases],
                "settings": self.settings.to_dict()}
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()

    def neighbours(self) -> dict[str, list[tuple[str, str, int]]]:
        """On a grid: case id -> ``[(neighbour id, axis, direction ±1), ...]`` (one step along one axis)."""
        if self.kind != "grid":
            return {}
        by_index = {c.grid_index: c.case_id for c in self.cases}
        names = list(self.axes)
        out: dict[str, list[tuple[str, str, int]]] = {}
        for c in self.cases:
            assert c.grid_index is not None
            lst = []
            for a, name in enumerate(names):
                for step in (-1, 1):
                    idx = list(c.grid_index)
                    idx[a] += step
                    other = by_index.get(tuple(idx))
                    if other is not None:
                        lst.append((other, name, step))
            out[c.case_id] = lst
        return out


def _case_id(i: int) -> str:
    return f"c{i:05d}"


def _ordered(names: Iterable[str]) -> tuple[str, ...]:
    seen: list[str] = []
    for n in names:
        if n not in seen:
            seen.append(n)
    return tuple(seen)


def grid_cases(axes: Mapping[str, Sequence[float]], settings: SweepSettings | None = None,
               source: str = "grid") -> CaseSet:
    """The Cartesian product of ``axes`` (the last axis varies fastest).

    Parameters
    ----------
    axes
        Parameter name -> its values (each validated; duplicates refused).
    settings
        Sweep-wide settings.
    source
        For the report.

    Returns
    -------
    CaseSet

    Examples
    --------
    >>> cs = grid_cases({"payload": [0.0, 1.0], "damping_scale": [0.5, 1.0, 1.5]})
    >>> len(cs), cs.cases[1].params, cs.cases[1].grid_index
    (6, {'payload': 0.0, 'damping_scale': 1.0}, (0, 1))
    """
    if not axes:
        raise CaseError("a grid needs at least one axis (for example --grid payload=-1:1:5)")
    clean: dict[str, tuple[float, ...]] = {}
    for name, values in axes.items():
        vals = tuple(check_parameter(name, v, f"grid axis {name}") for v in values)
        if not vals:
            raise CaseError(f"grid axis {name} has no values")
        if len(set(vals)) != len(vals):
            raise CaseError(f"grid axis {name} repeats a value: {list(vals)}")
        clean[name] = vals
    names = list(clean)
    count = math.prod(len(v) for v in clean.values())
    if count > MAX_CASES:
        raise CaseError(f"the grid has {count:,} cases ({' x '.join(str(len(v)) for v in clean.values())}); a sweep "
                        f"takes at most {MAX_CASES:,}: split it into several sweeps (each with its own --out) or "
                        "sample the ranges with --random N")
    cases = []
    for i, idx in enumerate(itertools.product(*(range(len(clean[n])) for n in names))):
        params = {n: clean[n][j] for n, j in zip(names, idx)}
        cases.append(Case(_case_id(i), params, tuple(idx)))
    return CaseSet(tuple(cases), tuple(names), "grid", clean, settings or SweepSettings(), source)


@dataclass(frozen=True)
class _Range:
    low: float
    high: float
    log: bool = False
    choices: tuple[float, ...] = ()


def random_cases(ranges: Mapping[str, Any], samples: int, seed: int = 0, settings: SweepSettings | None = None,
                 source: str = "random") -> CaseSet:
    """A seeded random sample: ``samples`` cases, each parameter drawn independently.

    Parameters
    ----------
    ranges
        Parameter name -> ``(low, high)`` (uniform), ``(low, high, "log")`` (log-uniform, both
        positive) or a list of values (a uniform choice).
    samples
        Number of cases (>= 1).
    seed
        Seed of :func:`numpy.random.default_rng` (the same seed gives the same cases).
    settings
        Sweep-wide settings.
    source
        For the report.

    Returns
    -------
    CaseSet

    Examples
    --------
    >>> cs = random_cases({"payload": (-1.0, 1.0), "rate": (200.0, 2000.0, "log")}, 3, seed=1)
    >>> len(cs), sorted(cs.cases[0].params)
    (3, ['payload', 'rate'])
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise CaseError(f"the number of random samples must be a positive integer; found {samples!r}")
    if samples > MAX_CASES:
        raise CaseError(f"{samples:,} random samples; a sweep takes at most {MAX_CASES:,} cases: split the study "
                        "into several sweeps (each with its own --out and --seed)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise CaseError(f"the seed must be a non-negative integer; found {seed!r}")
    if not ranges:
        raise CaseError("a random sample needs at least one parameter range (for example --grid payload=-1:1)")
    spec: dict[str, _Range] = {}
    for name, r in ranges.items():
        where = f"random range {name}"
        if isinstance(r, _Range):
            spec[name] = r
            continue
        if isinstance(r, (list, tuple)) and len(r) == 3 and r[2] == "log":
            lo, hi = check_parameter(name, r[0], where), check_parameter(name, r[1], where)
            if lo <= 0 or hi <= 0:
                raise CaseError(f"{where}: a log-uniform range needs positive bounds; found {r[0]!r}, {r[1]!r}")
            spec[name] = _Range(lo, hi, True)
        elif isinstance(r, tuple) and len(r) == 2:
            spec[name] = _Range(check_parameter(name, r[0], where), check_parameter(name, r[1], where))
        elif isinstance(r, (list, tuple)) and r:
            spec[name] = _Range(0.0, 0.0, False, tuple(check_parameter(name, v, where) for v in r))
        else:
            raise CaseError(f"{where}: expected (low, high), (low, high, 'log') or a list of values; found {r!r}")
        if not spec[name].choices and spec[name].high < spec[name].low:
            raise CaseError(f"{where}: the upper bound {spec[name].high!r} is below the lower {spec[name].low!r}")
    rng = np.random.default_rng(int(seed))
    names = list(spec)
    draws: dict[str, np.ndarray] = {}
    for name in names:  # one parameter at a time: adding a parameter does not change the others' draws order
        r = spec[name]
        if r.choices:
            draws[name] = np.array(r.choices)[rng.integers(0, len(r.choices), int(samples))]
        elif r.log:
            draws[name] = np.exp(rng.uniform(math.log(r.low), math.log(r.high), int(samples)))
        else:
            draws[name] = rng.uniform(r.low, r.high, int(samples))
    cases = tuple(Case(_case_id(i), {n: check_parameter(n, float(draws[n][i]), f"random case {i}") for n in names})
                  for i in range(int(samples)))
    return CaseSet(cases, tuple(names), "random", {}, settings or SweepSettings(), source)


def parse_axis(text: str, *, random: bool = False) -> tuple[str, Any]:
    """Parse one ``--grid`` option: ``NAME=a,b,c``, ``NAME=lo:hi:num[:log]`` or (random) ``NAME=lo:hi[:log]``.

    Parameters
    ----------
    text
        The option's value.
    random
        For :func:`random_cases`: ``lo:hi`` gives a range (a ``num`` is ignored), a list a choice.

    Returns
    -------
    (name, values)
        A list of values for a grid; a range tuple or a list for a random sample.

    Examples
    --------
    >>> parse_axis("payload=-1:1:3")
    ('payload', [-1.0, 0.0, 1.0])
    >>> parse_axis("rate=200:2000:log", random=True)
    ('rate', (200.0, 2000.0, 'log'))
    """
    if "=" not in text:
        raise CaseError(f"--grid {text!r}: expected NAME=VALUES (for example payload=-1:1:5 or rate=200,1000)")
    name, _, body = text.partition("=")
    name = name.strip()
    check_parameter(name, 1.0 if PARAMETERS.get(name, ("", "", ""))[2] != "finite" else 0.0, f"--grid {text!r}")

    def num(s: str) -> float:
        try:
            return float(s)
        except ValueError:
            raise CaseError(f"--grid {text!r}: {s!r} is not a number") from None

    body = body.strip()
    if ":" in body:
        parts = body.split(":")
        log = parts[-1].strip() == "log"
        if log:
            parts = parts[:-1]
        if random:
            if len(parts) not in (2, 3):
                raise CaseError(f"--grid {text!r}: a random range is lo:hi or lo:hi:log")
            lo, hi = num(parts[0]), num(parts[1])
            return name, ((lo, hi, "log") if log else (lo, hi))
        if len(parts) != 3:
            raise CaseError(f"--grid {text!r}: a grid range is lo:hi:num or lo:hi:num:log")
        lo, hi = num(parts[0]), num(parts[1])
        try:
            count = int(parts[2])
        except ValueError:
            raise CaseError(f"--grid {text!r}: the number of points {parts[2]!r} is not an integer") from None
        if count < 1:
            raise CaseError(f"--grid {text!r}: the number of points must be >= 1")
        if count > MAX_CASES:
            raise CaseError(f"--grid {text!r}: {count:,} points; a sweep takes at most {MAX_CASES:,} cases")
        if log:
            if lo <= 0 or hi <= 0:
                raise CaseError(f"--grid {text!r}: a log range needs positive bounds")
            vals = np.geomspace(lo, hi, count)
        else:
            vals = np.linspace(lo, hi, count)
        return name, [float(v) for v in vals]
    vals = [num(s) for s in body.split(",") if s.strip()]
    if not vals:
        raise CaseError(f"--grid {text!r}: no values")
    return name, vals


def _settings(body: Any, where: str) -> SweepSettings:
    if not isinstance(body, dict):
        raise CaseError(f"{where}: [settings] must be a table")
    unknown = set(body) - {"lever", "pose", "gravity"}
    if unknown:
        key = sorted(unknown)[0]
        close = difflib.get_close_matches(key, ["lever", "pose", "gravity"], n=1)
        raise CaseError(f"{where}: unknown key settings.{key}" + (f"; did you mean {close[0]!r}?" if close else ""))
    try:
        return SweepSettings(**{k: (tuple(v) if isinstance(v, list) else (v,) if k != "gravity" else v)
                                for k, v in body.items()})
    except InvalidInputError as exc:
        raise CaseError(f"{where}: {exc}") from None


def _toml_axis(name: str, spec: Any, where: str, random: bool) -> Any:
    if isinstance(spec, list):
        return spec if not random else list(spec)
    if isinstance(spec, dict):
        keys = set(spec)
        if random:
            if not keys <= {"low", "high", "log"} or not {"low", "high"} <= keys:
                raise CaseError(f"{where}: random.{name} must be a list or {{low = ..., high = ..., log = false}}")
            return (spec["low"], spec["high"], "log") if spec.get("log", False) else (spec["low"], spec["high"])
        if not keys <= {"start", "stop", "num", "log"} or not {"start", "stop", "num"} <= keys:
            raise CaseError(f"{where}: grid.{name} must be a list or {{start = ..., stop = ..., num = ..., log = false}}")
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise CaseError(f"{where}: grid.{name}.num must be a positive integer; found {num!r}")
        if num > MAX_CASES:
            raise CaseError(f"{where}: grid.{name}.num = {num:,}; a sweep takes at most {MAX_CASES:,} cases")
        lo = check_parameter(name, spec["start"], f"{where}: grid.{name}.start")
        hi = check_parameter(name, spec["stop"], f"{where}: grid.{name}.stop")
        if spec.get("log", False):
            if lo <= 0 or hi <= 0:
                raise CaseError(f"{where}: grid.{name} with log = true needs positive start and stop")
            return [float(v) for v in np.geomspace(lo, hi, num)]
        return [float(v) for v in np.linspace(lo, hi, num)]
    raise CaseError(f"{where}: {'random' if random else 'grid'}.{name} must be a list or a table; found {spec!r}")


def _read_toml(path: Path, text: str) -> CaseSet:
    where = str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{where}: TOML syntax error: {exc}") from None
    unknown = set(data) - {"case", "grid", "random", "settings"}
    if unknown:
        key = sorted(unknown)[0]
        close = difflib.get_close_matches(key, ["case", "grid", "random", "settings"], n=1)
        raise CaseError(f"{where}: unknown section [{key}]" + (f"; did you mean {close[0]!r}?" if close else
                        "; a cases file has [[case]] tables, or one [grid] or [random] table, and [settings]"))
    settings = _settings(data.get("settings", {}), where)
    given = [k for k in ("case", "grid", "random") if k in data]
    if len(given) != 1:
        raise CaseError(f"{where}: give exactly one of [[case]], [grid], [random]; found "
                        f"{', '.join(given) if given else 'none'}")
    kind = given[0]
    if kind == "grid":
        body = data["grid"]
        if not isinstance(body, dict):
            raise CaseError(f"{where}: [grid] must be a table")
        return grid_cases({k: _toml_axis(k, v, where, False) for k, v in body.items()}, settings, where)
    if kind == "random":
        body = dict(data["random"]) if isinstance(data["random"], dict) else None
        if body is None:
            raise CaseError(f"{where}: [random] must be a table")
        samples = body.pop("samples", None)
        seed = body.pop("seed", 0)
        if samples is None:
            raise CaseError(f"{where}: [random] needs samples = N")
        return random_cases({k: _toml_axis(k, v, where, True) for k, v in body.items()}, samples, seed,
                            settings, where)
    rows = data["case"]
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise CaseError(f"{where}: cases are written as [[case]] tables")
    return _explicit([(f"{where} case {i + 1}", r) for i, r in enumerate(rows)], settings, where)


def _explicit(rows: list[tuple[str, dict[str, Any]]], settings: SweepSettings, where: str) -> CaseSet:
    if not rows:
        raise CaseError(f"{where}: no cases")
    if len(rows) > MAX_CASES:
        raise CaseError(f"{where}: {len(rows):,} cases; a sweep takes at most {MAX_CASES:,}: split the file")
    cases = []
    ids: set[str] = set()
    for i, (at, row) in enumerate(rows):
        row = dict(row)
        cid = row.pop("case_id", None)
        cid = _case_id(i) if cid in (None, "") else str(cid).strip()
        if not cid or any(ch in cid for ch in ",\"\n\r") or cid != cid.strip():
            raise CaseError(f"{at}: case_id {cid!r} must be non-empty without commas, quotes or line breaks")
        if cid in ids:
            raise CaseError(f"{at}: case_id {cid!r} is used twice")
        ids.add(cid)
        params = {name: check_parameter(name, v, at) for name, v in row.items() if v not in ("", None)}
        if not params:
            raise CaseError(f"{at}: the case sets no parameter")
        cases.append(Case(cid, params))
    names = _ordered(n for c in cases for n in c.params)
    return CaseSet(tuple(cases), names, "file", {}, settings, where)


def _read_csv(path: Path, text: str) -> CaseSet:
    where = str(path)
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.reader(lines)
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise CaseError(f"{where}: the file is empty; it needs a header row of parameter names") from None
    if len(set(header)) != len(header):
        raise CaseError(f"{where}: the header repeats a column: {header}")
    for h in header:
        if h != "case_id":
            check_parameter(h, 1.0 if PARAMETERS.get(h, ("", "", ""))[2] != "finite" else 0.0, f"{where} header")
    rows = []
    for i, rec in enumerate(reader, start=2):
        if len(rec) != len(header):
            raise CaseError(f"{where} row {i}: {len(rec)} fields but the header has {len(header)}")
        rows.append((f"{where} row {i}", {h: v.strip() for h, v in zip(header, rec)}))
    return _explicit(rows, SweepSettings(), where)


def read_cases(path: str | Path) -> CaseSet:
    """Read a cases file: ``.csv`` or ``.toml`` (see the module docstring for the formats).

    Parameters
    ----------
    path
        The file.

    Returns
    -------
    CaseSet

    Raises
    ------
    CaseError
        Missing or unreadable file, unknown format, syntax error, unknown parameter, bad value,
        duplicate ``case_id``, each naming the file and the row.
    """
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise CaseError(f"cases file not found: {p}") from None
    except IsADirectoryError:
        raise CaseError(f"cases path is a directory, not a file: {p}") from None
    except UnicodeDecodeError:
        raise CaseError(f"{p} is not a UTF-8 text file") from None
    except OSError as exc:
        raise CaseError(f"cannot read cases file {p}: {exc.strerror}") from None
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return _read_csv(p, text)
    if suffix == ".toml":
        return _read_toml(p, text)
    raise CaseError(f"cases file {p}: unknown format {p.suffix or '(no extension)'!r}; use .csv or .toml")
