"""The package boundaries of docs/architecture.md, checked.

- sim_bridge (the simulator proper) never imports companion or arq_experiments: it must be an independent
  implementation of the other side of each wire, so a shared mistake cannot cancel out.
- companion never imports sim_bridge or arq_experiments (the Odroid has neither).
- arq_contracts imports only the standard library, numpy and pymavlink (no numba on the Odroid).
Checked twice: statically (every import statement, including function-level ones, and `-m companion`
subprocess calls) and dynamically (each sim_bridge module imported in a fresh interpreter).
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "sim_bridge": {"companion", "arq_experiments"},
    "companion": {"sim_bridge", "arq_experiments", "numba", "matplotlib"},
    "arq_contracts": {"companion", "sim_bridge", "arq_experiments", "numba", "scipy", "matplotlib"},
}
#: third-party roots arq_contracts may use (besides the standard library)
CONTRACTS_THIRD_PARTY = {"numpy", "pymavlink"}


def _modules(package: str) -> list[str]:
    out = []
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append(".".join(parts))
    return out


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, top-level module) of every import in the file, at any depth, plus `-m pkg` strings."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module.split(".")[0]))
        elif isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", "")) == "import_module":
            if node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                found.append((node.lineno, node.args[0].value.split(".")[0]))
        elif isinstance(node, (ast.List, ast.Tuple)):
            elts = node.elts
            for a, b in zip(elts, elts[1:]):
                if isinstance(a, ast.Constant) and a.value == "-m" and isinstance(b, ast.Constant) and isinstance(b.value, str):
                    found.append((node.lineno, b.value.split(".")[0]))
    return found


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_static_import_boundaries(package):
    bad = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for line, top in _imports(path):
            if top in FORBIDDEN[package]:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {top}")
    assert not bad, "\n".join(bad)


def test_contracts_use_only_stdlib_numpy_pymavlink():
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    bad = []
    for path in sorted((ROOT / "arq_contracts").rglob("*.py")):
        for line, top in _imports(path):
            if top not in stdlib and top not in CONTRACTS_THIRD_PARTY and top != "arq_contracts":
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {top}")
    assert not bad, "\n".join(bad)


def test_the_checker_sees_function_level_and_subprocess_imports(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from companion.core import X\n\ncmd = [sys.executable, '-m', 'companion.cli']\n")
    assert {top for _, top in _imports(probe)} >= {"companion"}
    assert [line for line, top in _imports(probe) if top == "companion"] == [2, 4]


def test_sim_bridge_modules_import_without_companion():
    """Every sim_bridge module, imported in one fresh interpreter, pulls in no companion module."""
    mods = _modules("sim_bridge")
    code = ("import importlib, sys\n"
            f"for m in {mods!r}:\n"
            "    importlib.import_module(m)\n"
            "bad = sorted(k for k in sys.modules if k.split('.')[0] in ('companion', 'arq_experiments'))\n"
            "print(','.join(bad))\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "", f"sim_bridge pulled in: {res.stdout.strip()}"


def test_companion_modules_import_without_simulator():
    mods = _modules("companion")
    code = ("import importlib, sys\n"
            f"for m in {mods!r}:\n"
            "    importlib.import_module(m)\n"
            "bad = sorted(k for k in sys.modules if k.split('.')[0] in ('sim_bridge', 'arq_experiments', 'numba'))\n"
            "print(','.join(bad))\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "", f"companion pulled in: {res.stdout.strip()}"
