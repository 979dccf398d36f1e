"""Every public function documents its parameters: the numpydoc Parameters section matches the signature.

A public function is one listed in the ``__all__`` of a public module (no
component of its dotted name starts with ``_``), except the command-line
commands, whose parameters are documented by their ``typer`` help texts. Its docstring must
have a ``Parameters`` section (numpydoc format) naming exactly the parameters
of its signature, in order (``*args`` and ``**kwargs`` as written); a function
without parameters needs none. The section is parsed here (a few lines, the
format's grammar: an entry is a line at the section's indentation, ``name`` or
``name : type``, several names separated by commas), so the test needs no
documentation toolchain. After python-control's ``tests/docstrings_test.py``.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

import pytest

import admittance

MODULES = sorted(m.name for m in pkgutil.walk_packages(admittance.__path__, prefix="admittance.")
                 if not any(part.startswith("_") for part in m.name.split(".")))


def _is_command(func: object) -> bool:
    """A ``typer`` command: its parameters carry their help texts in ``Annotated[..., typer.Option(...)]``."""
    return any("typer." in str(p.annotation) for p in inspect.signature(func).parameters.values())


def _public_functions() -> list[tuple[str, object]]:
    out, seen = [], set()
    for name in MODULES:
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", []):
            obj = getattr(module, attr, None)
            if (inspect.isfunction(obj) and obj.__module__.startswith("admittance") and id(obj) not in seen
                    and not _is_command(obj)):
                seen.add(id(obj))
                out.append((f"{obj.__module__}.{obj.__qualname__}", obj))
    return sorted(out, key=lambda t: t[0])


FUNCTIONS = _public_functions()


def documented_parameters(doc: str) -> list[str] | None:
    """The names in the numpydoc ``Parameters`` section of ``doc``, or ``None`` if there is none."""
    lines = inspect.cleandoc(doc).splitlines()
    for i in range(len(lines) - 1):
        if lines[i].strip() == "Parameters" and re.fullmatch(r"\s*-{3,}\s*", lines[i + 1]):
            indent = len(lines[i]) - len(lines[i].lstrip())
            names: list[str] = []
            j = i + 2
            while j < len(lines):
                line = lines[j]
                if j + 1 < len(lines) and line.strip() and re.fullmatch(r"\s*-{3,}\s*", lines[j + 1]):
                    break  # the next section
                if line.strip() and len(line) - len(line.lstrip()) == indent:
                    head = line.split(" : ", 1)[0].strip()
                    names.extend(n.strip() for n in head.split(","))
                j += 1
            return names
    return None


def signature_parameters(func: object) -> list[str]:
    """The parameter names of ``func`` as numpydoc writes them (``*args``, ``**kwargs``)."""
    out = []
    for p in inspect.signature(func).parameters.values():
        if p.name in ("self", "cls"):
            continue
        prefix = {inspect.Parameter.VAR_POSITIONAL: "*", inspect.Parameter.VAR_KEYWORD: "**"}.get(p.kind, "")
        out.append(prefix + p.name)
    return out


def test_there_are_public_functions():
    assert len(FUNCTIONS) > 50


@pytest.mark.parametrize("qualname, func", FUNCTIONS, ids=[q for q, _ in FUNCTIONS])
def test_parameters_section_matches_signature(qualname, func):
    want = signature_parameters(func)
    doc = func.__doc__ or ""
    assert doc.strip(), f"{qualname} has no docstring"
    got = documented_parameters(doc)
    if not want:
        assert not got, f"{qualname} documents parameters {got} it does not have"
        return
    assert got is not None, f"{qualname} has no Parameters section (parameters: {', '.join(want)})"
    assert got == want, f"{qualname}: the Parameters section names {got}, the signature {want}"


def test_the_parser_reads_numpydoc():
    doc = """Summary.

    Parameters
    ----------
    a : int
        First.
    b, c
        Two at once.
    **kwargs
        The rest.

    Returns
    -------
    int
    """
    assert documented_parameters(doc) == ["a", "b", "c", "**kwargs"]
    assert documented_parameters("No sections.") is None
