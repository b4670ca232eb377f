"""dvc.yaml lists, for the acquire stage, every simulator module the recordings come from, so that a
change to one re-records the bags and a change elsewhere in sim/ (the controllers) does not."""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent


def sim_imports(module: Path, seen: set[Path] | None = None) -> set[Path]:
    """The sim/ files `module` imports, directly or through other sim/ files."""
    seen = set() if seen is None else seen
    for node in ast.walk(ast.parse(module.read_text(encoding="utf-8"))):
        names = [node.module] if isinstance(node, ast.ImportFrom) and node.module else []
        if isinstance(node, ast.ImportFrom) and node.module == "sim":
            names = [f"sim.{alias.name}" for alias in node.names]
        for name in names:
            path = ROOT / (name.replace(".", "/") + ".py")
            if name.startswith("sim.") and path.exists() and path not in seen:
                seen.add(path)
                sim_imports(path, seen)
    return seen


def test_acquire_depends_on_every_sim_module_it_imports_and_not_on_the_drive_side() -> None:
    deps = set(yaml.safe_load((ROOT / "dvc.yaml").read_text(encoding="utf-8"))["stages"]["acquire"]["deps"])
    used = {str(path.relative_to(ROOT)) for path in sim_imports(ROOT / "pipeline" / "acquire.py")}
    listed = {dep for dep in deps if dep.startswith("sim")}
    assert used <= listed, f"acquire deps miss {sorted(used - listed)}"
    assert "sim/controllers.py" not in listed and "sim" not in listed
