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


def test_public_surface_is_exactly_all():
    # dir(admittance) lists __all__ and nothing else: no table of lazy names, no helper, no `annotations`.
    assert dir(admittance) == sorted(admittance.__all__)
    assert len(set(admittance.__all__)) == len(admittance.__all__)
    for hidden in ("_LAZY", "_exc_all", "_problem_all", "annotations", "importlib", "exceptions", "problem"):
        assert hidden not in dir(admittance), hidden
    for name in admittance.__all__:  # every listed name resolves (the lazy ones on first use)
        assert getattr(admittance, name) is not None, name
    assert dir(admittance) == sorted(admittance.__all__)  # loading them added nothing
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        _ = admittance.not_a_name


def test_entry_points_of_the_add_ons_are_reachable_from_the_top():
    # The hand-over and the add-ons, loaded on first use (their extras only when they run).
    assert admittance.export_controller is importlib.import_module("admittance.export").export_controller
    assert admittance.deploy is importlib.import_module("admittance.export").deploy
    assert admittance.report is importlib.import_module("admittance.report")
    assert admittance.run_sweep is importlib.import_module("admittance.sweep.run").run_sweep
    assert admittance.urdf_problem is importlib.import_module("admittance.robots.problem").urdf_problem


def test_design_fields_have_a_public_type():
    # Design.controller and Design.admittance are StateSpaceData, exported by the package; py.typed is shipped.
    import dataclasses
    from pathlib import Path

    fields = {f.name: f.type for f in dataclasses.fields(admittance.Design)}
    assert fields["controller"] == fields["admittance"] == "StateSpaceData"
    assert "StateSpaceData" in admittance.__all__
    assert admittance.StateSpaceData is importlib.import_module("admittance._lti").SS
    assert (Path(admittance.__file__).parent / "py.typed").is_file()
