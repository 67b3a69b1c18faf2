"""The floors of CONTRIBUTING.md hold: imports point down only, and no module outgrows 400 lines."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "madrep"
# package -> packages it must never import (directly, at any depth of the module)
FORBIDDEN = {
    "train": ("madrep.eval", "madrep.cli", "madrep.experiments"),
    "eval": ("madrep.train", "madrep.cli", "madrep.experiments"),
    "models": ("madrep.data", "madrep.envs", "madrep.train", "madrep.eval", "madrep.cli"),
    "data": ("madrep.models", "madrep.train", "madrep.eval", "madrep.cli", "madrep.load"),
    "envs": ("madrep.models", "madrep.train", "madrep.eval", "madrep.cli", "madrep.load"),
    "algorithms": ("madrep.train", "madrep.eval", "madrep.cli"),
    "agents": ("madrep.train", "madrep.eval", "madrep.cli", "madrep.experiments"),
}


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
    return out


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_imports_point_down(package):
    bad = [(p.name, m) for p in (ROOT / package).rglob("*.py") for m in _imports(p)
           if any(m == f or m.startswith(f + ".") for f in FORBIDDEN[package])]
    assert not bad, bad


def test_no_module_over_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in ROOT.rglob("*.py") if (n := len(p.read_text().splitlines())) > 400}
    assert not long, long


def test_building_the_command_line_imports_no_torch():
    import subprocess
    import sys

    code = "import sys, madrep.cli; madrep.cli._register(); print(int('torch' in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "0"
