"""The package's layering, read from the source (an AST walk, no imports): the library never
imports the apps, no app imports another, only ``pepperjax.config`` knows Hydra, and the
evaluation and the posterior do not depend on the simulator."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(level, module)`` of every import of a file (level > 0: relative)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(0, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            out.append((node.level, node.module or ""))
            if node.level and not node.module:  # from . import a, b
                out += [(node.level, a.name) for a in node.names]
    return out


def _library_files() -> list[Path]:
    return [p for p in (ROOT / "pepperjax").rglob("*.py") if "_baseline" not in p.parts]


def test_the_library_never_imports_the_apps():
    bad = [
        f"{p.relative_to(ROOT)}: {m}"
        for p in [*_library_files(), *(ROOT / "notebooks").glob("*.py")]
        for lvl, m in _imports(p)
        if lvl == 0 and m.split(".")[0] in {"experiments", "pepperjax_apps"}
    ]
    assert not bad, bad


def test_no_app_imports_another():
    apps = sorted((ROOT / "experiments").glob("*.py"))
    assert len(apps) > 5
    bad = []
    for p in apps:
        if p.name == "cli.py":  # the dispatcher imports every app's run
            continue
        for lvl, m in _imports(p):
            if lvl > 0 or m.split(".")[0] in {"experiments", "pepperjax_apps"}:
                bad.append(f"{p.name}: {'.' * lvl}{m}")
    assert not bad, bad


def test_only_the_config_package_knows_hydra():
    bad = [
        str(p.relative_to(ROOT))
        for p in _library_files()
        if "config" not in p.relative_to(ROOT / "pepperjax").parts
        and any(lvl == 0 and m.split(".")[0] in {"hydra", "omegaconf"} for lvl, m in _imports(p))
    ]
    assert not bad, bad


def test_evaluation_and_posterior_do_not_need_the_simulator():
    bad = []
    for pkg in ("evaluation", "posterior"):
        for p in (ROOT / "pepperjax" / pkg).rglob("*.py"):
            for lvl, m in _imports(p):
                absolute = lvl == 0 and m.startswith("pepperjax.sim")
                relative = lvl == 2 and (m == "sim" or m.startswith("sim."))
                if absolute or relative:
                    bad.append(f"{p.relative_to(ROOT)}: {m}")
    assert not bad, bad
