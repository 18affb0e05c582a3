"""The core imports no plugin; plugins import only the public API; import stays light."""
import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parent.parent
PUBLIC = {"epframework", "epframework.api", "epframework.engine"}


def imports(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


def test_core_imports_no_plugin():
    for p in (ROOT / "epframework").rglob("*.py"):
        for m in imports(p):
            assert not m.startswith("ep_plugins"), f"{p} imports {m}"


def test_plugins_use_only_the_public_api():
    for p in (ROOT / "plugins").rglob("*.py"):
        for m in imports(p):
            if m.startswith("epframework"):
                assert m in PUBLIC, f"{p} imports {m}; use epframework.api"


def test_import_is_light():
    code = "import sys, epframework, epframework.api; print('numba' in sys.modules, 'h5py' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.split()
    assert out == ["False", "False"]


def test_the_engine_modules_import_each_other_one_way():
    """``engine/lattice.py`` (the rule) builds on the schemes (``scheme``, ``avalanche``, ``timed``,
    ``resolve``); none of those imports the rule back, at module level or inside a function (type
    hints aside, under ``TYPE_CHECKING``)."""
    engine = ROOT / "epframework" / "engine"
    for name in ("scheme", "avalanche", "timed", "resolve", "exact"):
        tree = ast.parse((engine / f"{name}.py").read_text(encoding="utf-8"))
        hints = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
                 for n in ast.walk(node)}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and id(node) not in hints:
                assert node.module != "lattice" or node.level != 1, f"engine/{name}.py imports engine/lattice.py"
