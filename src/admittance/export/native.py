"""The exported C step function, compiled on the fly and called through :mod:`ctypes`.

:class:`NativeRuntime` renders the C99 code of a deployed controller
(:func:`~admittance.export.c.render_c`, the files ``admittance export`` writes), compiles it
with the system C compiler (``$CC``, else ``cc``, else ``gcc``) into a shared library
together with a five-function shim (a heap-allocated ``admittance_controller_state`` and
its ``energy``, ``dissipated`` and ``x`` fields, so that Python needs no copy of the
struct's layout), loads it and steps it. Its interface is :class:`~admittance.export.runtime.Runtime`'s
(``step(y, w2, dt)`` returning ``u`` with the status word in ``status``, ``energy``,
``dissipated``, ``x``, ``reset``, ``run``): a simulation takes either, and with the native
one it runs the very code the robot runs (the same source text, the compiler's own
floating point). ``guard=False`` compiles with ``-DADMITTANCE_GUARD=0``.

Builds are cached per process by the SHA-256 of the source and the flags; the library file
is removed once loaded (it stays mapped). No compiler, or a failed build, raises
:class:`~admittance.exceptions.CompilerUnavailableError` with the reason;
:func:`runtime_for` falls back to the Python model then.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import CompilerUnavailableError, InvalidInputError
from .c import HEADER, SOURCE, render_c
from .runtime import Runtime, RuntimeRun, run_steps

if TYPE_CHECKING:  # pragma: no cover
    from .deployed import DeployedController

__all__ = ["NativeRuntime", "find_compiler", "runtime_for", "COMPILE_FLAGS"]

Matrix = NDArray[np.float64]

#: Flags of the on-the-fly build (the strict set of the test suite, optimized, position independent).
COMPILE_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-fPIC", "-shared")

_SHIM = r"""
#include <stdlib.h>
#include "admittance_controller.h"
void *admittance_native_new(void)
{
    admittance_controller_state *s = (admittance_controller_state *)malloc(sizeof(admittance_controller_state));
    if (s != NULL) {
        admittance_controller_init(s);
    }
    return s;
}
void admittance_native_free(void *s) { free(s); }
void admittance_native_reset(void *s) { admittance_controller_reset((admittance_controller_state *)s); }
unsigned admittance_native_update(void *s, double dt, const double y[], const double w2[], double u[])
{
    return admittance_controller_update((admittance_controller_state *)s, dt, y, w2, u);
}
void admittance_native_read(const void *s, double out[])
{
    const admittance_controller_state *t = (const admittance_controller_state *)s;
    int i;
    out[0] = t->energy;
    out[1] = t->dissipated;
    for (i = 0; i < ADMITTANCE_NX; ++i) {
        out[2 + i] = (double)t->x[i];
    }
}
"""

_LIBRARIES: dict[str, ctypes.CDLL] = {}
_DOUBLES = ctypes.POINTER(ctypes.c_double)


def find_compiler() -> str:
    """The C compiler of the on-the-fly build.

    Returns
    -------
    str
        The path of ``$CC`` (when set), else of ``cc``, else of ``gcc``.

    Raises
    ------
    CompilerUnavailableError
        None of them is on ``PATH``.
    """
    names = [n for n in (os.environ.get("CC", "").split(" ")[0], "cc", "gcc") if n]
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    raise CompilerUnavailableError(
        f"no C compiler to build the exported step function (looked for {', '.join(names)} on PATH); install one "
        "(e.g. gcc) or set CC, or use the Python runtime model admittance.export.Runtime (the same algorithm)")


def _build(files: dict[str, str], flags: Sequence[str]) -> ctypes.CDLL:
    key = hashlib.sha256("\0".join([files[HEADER], files[SOURCE], *flags]).encode()).hexdigest()
    lib = _LIBRARIES.get(key)
    if lib is not None:
        return lib
    cc = find_compiler()
    suffix = ".dylib" if sys.platform == "darwin" else ".so"
    with tempfile.TemporaryDirectory(prefix="admittance-native-") as tmp:
        d = Path(tmp)
        for name, text in files.items():
            (d / name).write_text(text, encoding="utf-8")
        (d / "admittance_native.c").write_text(_SHIM, encoding="utf-8")
        out = d / f"admittance_native{suffix}"
        cmd = [cc, *flags, "-o", str(out), str(d / SOURCE), str(d / "admittance_native.c")]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise CompilerUnavailableError(f"the C compiler {cc} could not be run: {exc}") from None
        if done.returncode != 0:
            tail = (done.stderr or done.stdout).strip()[-2000:]
            raise CompilerUnavailableError(f"{cc} failed to build the exported step function "
                                           f"(exit {done.returncode}): {tail}")
        try:
            lib = ctypes.CDLL(str(out))
        except OSError as exc:
            raise CompilerUnavailableError(f"the library built by {cc} cannot be loaded: {exc}") from None
    lib.admittance_native_new.restype = ctypes.c_void_p
    lib.admittance_native_new.argtypes = []
    lib.admittance_native_free.restype = None
    lib.admittance_native_free.argtypes = [ctypes.c_void_p]
    lib.admittance_native_reset.restype = None
    lib.admittance_native_reset.argtypes = [ctypes.c_void_p]
    lib.admittance_native_update.restype = ctypes.c_uint
    lib.admittance_native_update.argtypes = [ctypes.c_void_p, ctypes.c_double, _DOUBLES, _DOUBLES, _DOUBLES]
    lib.admittance_native_read.restype = None
    lib.admittance_native_read.argtypes = [ctypes.c_void_p, _DOUBLES]
    _LIBRARIES[key] = lib
    return lib


class NativeRuntime:
    """The generated C step function of a deployed controller, compiled and loaded with :mod:`ctypes`.

    Interchangeable with :class:`~admittance.export.runtime.Runtime` (same methods and
    attributes; ``x``, ``energy`` and ``dissipated`` are read from the C state).

    Parameters
    ----------
    controller
        The deployed controller (:func:`~admittance.export.deployed.deploy`).
    guard
        ``False`` compiles the step with ``-DADMITTANCE_GUARD=0`` (the linear controller with
        the saturation alone).
    precision
        ``"double"`` or ``"float"`` (:func:`~admittance.export.c.render_c`).

    Raises
    ------
    CompilerUnavailableError
        No C compiler, or the build failed.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> from admittance.export import deploy
    >>> from admittance.synthesis import design
    >>> dep = deploy(design(paper(), gamma=11.0), 1000.0, measure_float=False)
    >>> try:
    ...     rt = NativeRuntime(dep)
    ... except CompilerUnavailableError:
    ...     rt = Runtime(dep)  # the same algorithm in Python
    >>> u = rt.step([0.0], [1.0])
    >>> rt.status
    1
    """

    def __init__(self, controller: "DeployedController", *, guard: bool = True, precision: str = "double") -> None:
        self.controller = controller
        self.guard = bool(guard)
        self.period = controller.period
        flags = list(COMPILE_FLAGS) + ([] if self.guard else ["-DADMITTANCE_GUARD=0"])
        self._lib = _build(render_c(controller, precision), flags)
        handle = self._lib.admittance_native_new()
        if not handle:
            raise MemoryError("admittance_native_new: out of memory")
        self._state = ctypes.c_void_p(handle)
        self._finalizer = weakref.finalize(self, self._lib.admittance_native_free, self._state)
        self._nx = controller.A.shape[0]
        self._nu = controller.C.shape[0]
        self._u = np.zeros(self._nu)
        self._read = np.zeros(2 + self._nx)
        self.status = 0

    def reset(self) -> None:
        """Back to the initial state; the next step is a bumpless start."""
        self._lib.admittance_native_reset(self._state)
        self.status = 0

    def _fields(self) -> Matrix:
        self._lib.admittance_native_read(self._state, self._read.ctypes.data_as(_DOUBLES))
        return self._read

    @property
    def energy(self) -> float:
        """The observer's port energy ``E`` [J] (the C state's ``energy``)."""
        return float(self._fields()[0])

    @property
    def dissipated(self) -> float:
        """The passivity controller's cumulative dissipation [J] (the C state's ``dissipated``)."""
        return float(self._fields()[1])

    @property
    def x(self) -> Matrix:
        """The controller state ``s`` (a copy, in double)."""
        return self._fields()[2:].copy()

    def step(self, y: ArrayLike, w2: ArrayLike, dt: float | None = None) -> Matrix:
        """One call of ``admittance_controller_update``: the torques; the status word in :attr:`status`.

        Parameters
        ----------
        y
            Measurements ``y[k]`` (p,).
        w2
            Interaction force ``w2[k]`` (q2,).
        dt
            Measured time since the previous step [s]; the design period by default.

        Returns
        -------
        (m,) array
            The torques ``u[k]``.
        """
        K = self.controller
        yv = np.ascontiguousarray(y, dtype=float).reshape(-1)
        wv = np.ascontiguousarray(w2, dtype=float).reshape(-1)
        if yv.shape != (K.ny,) or wv.shape != (K.nw2,):
            raise InvalidInputError(f"expected y ({K.ny},) and w2 ({K.nw2},); found {yv.shape}, {wv.shape}")
        h = self.period if dt is None else float(dt)
        u = self._u
        self.status = int(self._lib.admittance_native_update(
            self._state, h, yv.ctypes.data_as(_DOUBLES), wv.ctypes.data_as(_DOUBLES), u.ctypes.data_as(_DOUBLES)))
        return u.copy()

    def run(self, y: ArrayLike, w2: ArrayLike, dt: ArrayLike | None = None) -> RuntimeRun:
        """Step through input sequences from the present state (as :meth:`Runtime.run`).

        Parameters
        ----------
        y : (N, p) array
            Measurements.
        w2 : (N, q2) array
            Interaction forces.
        dt : (N,) array, optional
            Measured periods (the design period by default).

        Returns
        -------
        RuntimeRun
        """
        return run_steps(self, self._nu, y, w2, dt)


def runtime_for(controller: "DeployedController", *, guard: bool = True,
                native: bool | None = None) -> tuple[NativeRuntime | Runtime, str]:
    """The deployed controller's step function: the compiled C one when possible, else the Python model.

    Parameters
    ----------
    controller
        The deployed controller.
    guard
        The run-time guard on (the default) or compiled out.
    native
        ``True``: the C step, or raise; ``False``: the Python model; ``None`` (default): the C
        step when a compiler works, else the Python model.

    Returns
    -------
    runtime, backend
        The step object and ``"c"`` or ``"python"`` (with ``native=None`` and no compiler,
        ``"python (no C compiler: <reason>)"``).

    Raises
    ------
    CompilerUnavailableError
        ``native=True`` and no working compiler.
    """
    if native is False:
        return Runtime(controller, guard=guard), "python"
    try:
        return NativeRuntime(controller, guard=guard), "c"
    except CompilerUnavailableError as exc:
        if native:
            raise
        return Runtime(controller, guard=guard), f"python (no C compiler: {exc})"
