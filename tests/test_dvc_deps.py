"""dvc.yaml lists, for the acquire stage, every project module the recordings come from, so that a
change to one re-records the bags and a change elsewhere (the drive stage's side) does not."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
# dvc.yaml: these change no output
PLUMBING = {f"pipeline/runtime/{name}.py" for name in
            ("cli", "config", "config_schema", "errors", "progress", "monitor", "atomic")}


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
    # the patrols' driver: a real dependency
    assert {"sim/control/controllers.py", "pipeline/acquisition/patrol.py"} <= used


def test_the_params_check_runs_before_every_other_stage() -> None:
    """`dvc dag` puts the `params` stage (python -m pipeline.params check) upstream of every stage, so a bad
    `dvc exp run -S` value fails before DVC removes any output; the check itself reads all of params.yaml."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text(encoding="utf-8"))["stages"]
    assert stages["params"]["cmd"] == "python -m pipeline.params check"
    checked = {"params.yaml", "conf", "pipeline/params.py", "pipeline/runtime/config.py",
               "pipeline/runtime/config_schema.py"}
    assert checked <= set(stages["params"]["deps"])
    dvc = str(Path(sys.executable).parent / "dvc")
    dot = subprocess.run([dvc, "dag", "--dot"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    edges = {tuple(part.strip().strip('"') for part in line.rstrip(";").split("->"))
             for line in dot.splitlines() if "->" in line}
    assert not any(target == "params" for _, target in edges)
    assert {target for source, target in edges if source == "params"} == set(stages) - {"params"}
