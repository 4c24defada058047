"""The dependency rule (docs/ARCHITECTURE.md, "Layout"): `service/` runs without the packages beside
it, so no module under it imports model_export, benchmarks or the `imos` command line (imos_cli).
Read from the syntax tree: import statements anywhere (also inside functions) and
importlib.import_module / __import__ calls with a literal name; comments and strings don't count."""

from __future__ import annotations

import ast
from pathlib import Path

SERVICE = Path(__file__).resolve().parents[1] / "service"
OUTSIDE = ("model_export", "benchmarks", "imos_cli")


def imported_modules(source: str) -> list[tuple[int, str]]:
    """(line, module) of every import in `source`, relative imports left out (they stay inside)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name in ("import_module", "__import__"):
                out.append((node.lineno, node.args[0].value))
    return out


def _outside(module: str) -> bool:
    return module.split(".")[0] in OUTSIDE


def test_the_checker_finds_every_kind_of_import():
    src = ("# import model_export (a comment)\n'from model_export import x'\n"
           "import model_export.train\nfrom model_export.synth import check\n"
           "def f():\n    from benchmarks import runtime\n    import importlib\n"
           "    importlib.import_module('model_export.export')\n    __import__('imos_cli')\n"
           "from .schemas import x\nimport service.body\n")
    found = sorted((line, m) for line, m in imported_modules(src) if _outside(m))
    assert found == [(3, "model_export.train"), (4, "model_export.synth"), (6, "benchmarks"),
                     (8, "model_export.export"), (9, "imos_cli")]


def test_service_imports_nothing_from_outside_it():
    files = sorted(SERVICE.rglob("*.py"))
    assert len(files) > 50  # the whole package was read
    bad = [f"{f.relative_to(SERVICE.parent)}:{line}: {m}" for f in files
           for line, m in imported_modules(f.read_text(encoding="utf-8")) if _outside(m)]
    assert not bad, "service/ must not import these:\n" + "\n".join(bad)
