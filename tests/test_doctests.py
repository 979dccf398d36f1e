"""Run every docstring example of the package as a doctest."""

import doctest
import importlib
import pkgutil

import pytest

import admittance

MODULES = sorted(
    m.name for m in pkgutil.walk_packages(admittance.__path__, prefix="admittance.") if m.name != "admittance.__main__"
)


@pytest.mark.parametrize("name", MODULES)
def test_module_doctests(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
