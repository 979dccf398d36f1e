"""API hygiene: every module declares __all__ and documents what it exports; the package imports fast."""

import importlib
import inspect
import pkgutil
import subprocess
import sys

import pytest

import admittance

MODULES = sorted(m.name for m in pkgutil.walk_packages(admittance.__path__, prefix="admittance."))


@pytest.mark.parametrize("name", MODULES)
def test_module_has_all_and_docstrings(name):
    module = importlib.import_module(name)
    assert module.__doc__ and module.__doc__.strip(), f"{name} has no module docstring"
    assert hasattr(module, "__all__"), f"{name} does not declare __all__"
    for attr in module.__all__:
        obj = getattr(module, attr)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert obj.__doc__ and obj.__doc__.strip(), f"{name}.{attr} has no docstring"


@pytest.mark.slow
def test_import_does_not_load_heavy_optional_modules():
    # python-control, cvxpy, matplotlib and slycot are imported only where they are used.
    code = (
        "import sys, admittance, admittance.cli; "
        "print(sorted(m for m in ('control', 'cvxpy', 'matplotlib', 'slycot', 'cvxopt') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_package_exports_the_method():
    # The entry points are importable from the package, loaded on first use.
    for name in ("design", "h2_design", "feedforward_design", "robust_design", "check_theorem2", "joints_problem",
                 "joint_problem", "state_space_problem", "hinf_norm", "h2_norm", "passivity"):
        assert name in admittance.__all__, name
        assert callable(getattr(admittance, name)), name
    assert admittance.feedforward_design is importlib.import_module("admittance.feedforward").feedforward_design


def test_passivity_module_is_not_shadowed():
    # The function admittance.analysis.passivity and its module have different names.
    from admittance.analysis import passivity

    module = importlib.import_module("admittance.analysis.positive_real")
    assert inspect.ismodule(module) and module.passivity is passivity
