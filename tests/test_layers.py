"""The layering of docs/architecture.md holds: no package imports a layer above it."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("data_schema", "lmnet", "fitting", "bodycorr")
ALLOWED = {
    "data_schema": {"data_schema"},
    "lmnet": {"data_schema", "lmnet"},
    "fitting": {"data_schema", "fitting"},
    "bodycorr": {"data_schema", "lmnet", "fitting", "bodycorr"},
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found & set(PACKAGES)


@pytest.mark.parametrize("package", PACKAGES)
def test_package_imports_only_lower_layers(package):
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, f"package {package} has no modules"
    bad = {str(f.relative_to(ROOT)): sorted(_imports(f) - ALLOWED[package]) for f in files}
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, f"layer violations: {bad}"


def test_no_package_imports_anny():
    for package in PACKAGES:
        for f in (ROOT / package).rglob("*.py"):
            tree = ast.parse(f.read_text())
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    assert all(a.name.split(".")[0] != "anny" for a in node.names), f
                elif isinstance(node, ast.ImportFrom) and node.module:
                    assert node.module.split(".")[0] != "anny", f
