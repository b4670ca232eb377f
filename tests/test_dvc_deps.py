"""dvc.yaml lists, for the acquire stage, every project module the recordings come from, so that a
change to one re-records the bags and a change elsewhere (the drive stage's side) does not."""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
PLUMBING = {"pipeline/cli.py", "pipeline/config.py", "pipeline/errors.py", "pipeline/progress.py",
            "pipeline/monitor.py"}  # dvc.yaml: these change no output


def project_imports(module: Path, seen: set[Path] | None = None) -> set[Path]:
    """The sim/ and pipeline/ files `module` imports, directly or through other project files."""
    seen = set() if seen is None else seen
    for node in ast.walk(ast.parse(module.read_text(encoding="utf-8"))):
        names = [node.module] if isinstance(node, ast.ImportFrom) and node.module else []
        if isinstance(node, ast.ImportFrom) and node.module in ("sim", "pipeline"):
            names = [f"{node.module}.{alias.name}" for alias in node.names]
        for name in names:
            path = ROOT / (name.replace(".", "/") + ".py")
            if name.split(".")[0] in ("sim", "pipeline") and path.exists() and path not in seen:
                seen.add(path)
                project_imports(path, seen)
    return seen


def test_acquire_depends_on_every_module_it_imports_and_not_on_the_drive_stage() -> None:
    deps = set(yaml.safe_load((ROOT / "dvc.yaml").read_text(encoding="utf-8"))["stages"]["acquire"]["deps"])
    used = {str(path.relative_to(ROOT)) for path in project_imports(ROOT / "pipeline" / "acquire.py")}
    used -= PLUMBING
    assert used <= deps, f"acquire deps miss {sorted(used - deps)}"
    assert "sim" not in deps and "pipeline/drive.py" not in deps
    assert {"sim/controllers.py", "pipeline/patrol.py"} <= used  # the patrols' driver: a real dependency
