"""Imports point one way: hrc -> humans -> navstack. navstack is the robot's software."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {"navstack": {"hrc", "humans", "pymunk"}, "humans": {"hrc"}}


def _imported_roots(path: Path) -> set[str]:
    roots = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            roots |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_never_imports_what_sits_above_it(package):
    offenders = {str(p.relative_to(ROOT)): sorted(_imported_roots(p) & FORBIDDEN[package])
                 for p in (ROOT / package).rglob("*.py")}
    assert not {k: v for k, v in offenders.items() if v}


def test_no_module_level_random_state():
    for path in [*ROOT.glob("navstack/**/*.py"), *ROOT.glob("hrc/**/*.py")]:
        text = path.read_text()
        assert "np.random.seed" not in text and "random.seed(" not in text, path
