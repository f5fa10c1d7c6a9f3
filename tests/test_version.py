"""The version is written once, in ``mjlos/__init__.py``: pyproject reads it from there."""

import ast
from pathlib import Path

import tomllib

import mjlos

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_takes_the_version_from_the_package():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in meta["project"], "pyproject.toml writes a version of its own"
    assert "version" in meta["project"]["dynamic"]
    assert meta["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "mjlos.__version__"}


def test_the_version_is_a_literal_setuptools_can_read_without_importing():
    """setuptools reads ``attr`` statically when it is a plain string assignment."""
    tree = ast.parse((ROOT / "mjlos" / "__init__.py").read_text())
    found = [
        node.value.value
        for node in tree.body
        if isinstance(node, ast.Assign)
        and any(isinstance(t, ast.Name) and t.id == "__version__" for t in node.targets)
        and isinstance(node.value, ast.Constant)
    ]
    assert found == [mjlos.__version__]
    assert all(part.isdigit() for part in mjlos.__version__.split("."))
