"""The core never imports concrete solvers, structures or the application layer (validation
cases and benchmarks): the registry is the one bridge."""
import ast
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "ibframe"


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


def _core_files():
    """Every Python file of the core, subpackages included."""
    return sorted(p for p in CORE.rglob("*.py") if "__pycache__" not in p.parts)


def test_core_does_not_import_solvers_or_structures():
    files = _core_files()
    assert len(files) >= 10
    bad = [(str(f.relative_to(CORE)), m) for f in files for m in _imports(f)
           if m.split(".")[0] in ("solvers", "structures")]
    assert bad == []


def test_core_does_not_import_the_application_layer():
    """``validation`` (cases, benchmarks, their plots) is found through entry points only."""
    files = _core_files()
    assert len(files) >= 10
    bad = [(str(f.relative_to(CORE)), m) for f in files for m in _imports(f)
           if m.split(".")[0] == "validation"]
    assert bad == []


def test_lbm_is_found_through_the_registry():
    from ibframe.registry import available_solvers, get_solver
    assert "lbm" in available_solvers()
    cls = get_solver("lbm")
    assert cls.name == "lbm" and cls.__module__.startswith("solvers.lbm")
