"""dvc.yaml's stages depend on the code and data they use and declare the parameters they read, checked from
the code itself: every first-party module a stage's `cmd` imports (transitively, found statically) lies under
one of its file or folder deps, every configuration key those modules read lies in its `params:`, and every
path they read that another stage writes is a dep. A stale list would let a change pass without re-running
the stage."""

from __future__ import annotations

import ast
import copy
import itertools
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
FIRST_PARTY = ("pipeline", "sim")
PARAMS_FILE = "params.yaml"
PARAMS_CHECK = "reports/params/valid.json"  # the params stage's output: all other stages run after it
# Imported by the stages, yet change no output (dvc.yaml's header says why); all else they import is a dep.
PLUMBING = frozenset(f"pipeline/runtime/{name}.py" for name in ("cli", "errors", "progress"))
# Accepts or refuses params.yaml: the params stage's output, plumbing for the stages after that.
VALIDATION = frozenset({"pipeline/runtime/config_schema.py"})
# Read whichever key their caller names: the scan sees that key at the call site (`require(cfg, "a.b")`).
ACCESSORS = frozenset({"pipeline/runtime/config.py"})
# How the code hands the whole configuration around: a parameter `cfg: DictConfig`.
ROOT_NAME, ROOT_TYPE = "cfg", "DictConfig"
WHOLE_READERS = frozenset({"to_container", "to_yaml", "to_object", "create", "save"})  # OmegaConf's
ITERATORS = frozenset({"items", "keys", "values"})
KEY = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")  # a dotted configuration key
INTERPOLATION = re.compile(r"\$\{\s*([A-Za-z_][\w.]*)\s*\}")  # dvc.yaml's `${key}`


# --- the import graph --------------------------------------------------------------------------------------

@cache
def module_files() -> dict[str, Path]:
    """Every first-party module by dotted name (a package by its `__init__.py`)."""
    files = {}
    for package in FIRST_PARTY:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return files


def runtime_nodes(tree: ast.AST) -> Iterator[ast.AST]:
    """The nodes of `tree` that run: an `if TYPE_CHECKING:` body imports nothing at run time."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and ast.unparse(node.test).endswith("TYPE_CHECKING"):
            for child in node.orelse:
                yield child
                yield from runtime_nodes(child)
            continue
        yield node
        yield from runtime_nodes(node)


def with_parents(name: str) -> set[str]:
    """Importing `a.b.c` runs `a` and `a.b` too."""
    parts = name.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts) + 1)}


def imported_names(tree: ast.AST, package: str) -> set[str]:
    """Every module name `tree` (a module of `package`) may import, functions' imports included; for
    `from a import b`, both `a` and `a.b` (b may be a module)."""
    names: set[str] = set()
    for node in runtime_nodes(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                names |= with_parents(alias.name)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: `from .x import y` inside `package`
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            names |= with_parents(base) | {f"{base}.{alias.name}" for alias in node.names}
    return names


@cache
def direct_imports(module: str) -> frozenset[str]:
    """The first-party modules `module` imports."""
    files = module_files()
    path = files[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names = imported_names(ast.parse(path.read_text(encoding="utf-8")), package)
    return frozenset(name for name in names if name in files and name != module)


@cache
def imported_modules(module: str) -> frozenset[str]:
    """`module` and every first-party module it imports, directly or through others."""
    seen, todo = {module, *with_parents(module)} & set(module_files()), [module]
    while todo:
        for name in direct_imports(todo.pop()) - seen:
            seen.add(name)
            todo.append(name)
    return frozenset(seen)


@cache
def is_inert(path: Path) -> bool:
    """A package `__init__.py` holding only its docstring runs nothing that could change an output."""
    body = ast.parse(path.read_text(encoding="utf-8")).body
    return path.name == "__init__.py" and all(
        isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) for node in body)


# --- the configuration keys read ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Read:
    """One configuration key (dotted; "" for the whole configuration) read at `where`."""

    key: str
    where: str


def literal_parts(node: ast.AST) -> Iterator[ast.AST]:
    """`node` and, inside dict, list and tuple literals, their elements."""
    yield node
    if isinstance(node, ast.Dict | ast.List | ast.Tuple):
        for item in node.values if isinstance(node, ast.Dict) else node.elts:
            yield from literal_parts(item)


def function_reads(function: ast.FunctionDef | ast.AsyncFunctionDef, where: str) -> Iterator[Read]:
    """The keys `function` reads from its `cfg: DictConfig` parameter: `cfg.a.b`, `cfg["a"]`, `cfg.get("a")`,
    also through local aliases (`tcfg = cfg.train`); `f(cfg, "a.b")` (OmegaConf.select, require, count);
    `f(cfg, [keys])` (params_hash); OmegaConf.to_container/to_yaml/create of `cfg` itself reads all of it.
    Passing `cfg` on (`plan(cfg)`) reads nothing here: the callee's own scan sees its reads."""
    parents = {child: node for node in ast.walk(function) for child in ast.iter_child_nodes(node)}
    aliases: dict[str, str] = {ROOT_NAME: ""}

    def key_of(node: ast.AST) -> str | None:
        """The key `node` stands for when it is `cfg`, an alias, or a chain of attributes and items."""
        inner, step = None, None
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load):
            return aliases.get(node.id)
        if isinstance(node, ast.Attribute) and node.attr not in ITERATORS | {"get"}:
            inner, step = key_of(node.value), node.attr
        elif isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant):
            inner, step = key_of(node.value), node.slice.value
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get"
              and node.args and isinstance(node.args[0], ast.Constant)):
            inner, step = key_of(node.func.value), node.args[0].value
        if inner is None or not isinstance(step, str):
            return None
        return f"{inner}.{step}" if inner else step

    def extended(node: ast.AST) -> bool:
        """Whether `node`'s parent makes a longer key of it (then only the longer one is a read)."""
        parent = parents.get(node)
        return (isinstance(parent, ast.Attribute | ast.Subscript | ast.Call)
                and node in (getattr(parent, "value", None), getattr(parent, "func", None))
                and key_of(parent) is not None)

    # A chain assigned to a name (`ex = cfg.extract`, tuples too) is read through that name, not there.
    sources = set()
    for node in ast.walk(function):
        if isinstance(node, ast.Assign) and len(node.targets) == 1:
            target, value = node.targets[0], node.value
            pairs = (zip(target.elts, value.elts, strict=False)
                     if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) else [(target, value)])
            for name, chain in pairs:
                key = key_of(chain)
                if isinstance(name, ast.Name) and key:
                    aliases[name.id] = key
                    sources.add(chain)
    for node in ast.walk(function):
        line = f"{where}:{getattr(node, 'lineno', function.lineno)}"
        if isinstance(node, ast.Call):
            for arg, keys in itertools.pairwise(node.args):
                base = key_of(arg) if isinstance(arg, ast.Name) else None
                if base is not None:
                    yield from (Read(f"{base}.{key.value}".lstrip("."), line) for key in literal_parts(keys)
                                if isinstance(key, ast.Constant) and isinstance(key.value, str)
                                and KEY.match(key.value))
            called = node.func.attr if isinstance(node.func, ast.Attribute) else None
            values = [*node.args, *(keyword.value for keyword in node.keywords)]
            if called in WHOLE_READERS and any(key_of(part) == "" for v in values
                                               for part in literal_parts(v)):
                yield Read("", line)
            if called in ITERATORS and key_of(node.func.value) is not None:
                yield Read(key_of(node.func.value), line)
        key = key_of(node)
        if key and node not in sources and not extended(node):
            yield Read(key, line)


def parameters(function: ast.FunctionDef | ast.AsyncFunctionDef) -> list[ast.arg]:
    return [*function.args.posonlyargs, *function.args.args, *function.args.kwonlyargs]


@cache
def module_reads(module: str) -> tuple[Read, ...]:
    """The keys every function of `module` with a `cfg: DictConfig` parameter reads from it."""
    path = module_files()[module]
    where = str(path.relative_to(ROOT))
    if where in ACCESSORS:
        return ()
    return tuple(read for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
                 if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
                 and any(arg.arg == ROOT_NAME and arg.annotation is not None
                         and ROOT_TYPE in ast.unparse(arg.annotation) for arg in parameters(node))
                 for read in function_reads(node, where))


# --- the check ---------------------------------------------------------------------------------------------

def stage_module(cmd: str) -> str:
    """The module `python -m <module> ...` runs."""
    words = shlex.split(cmd)
    assert words[:2] == ["python", "-m"], f"{cmd!r}: every stage runs `python -m <module>`"
    return words[2]


def covers(dep: str, path: str) -> bool:
    return path == dep or path.startswith(dep.rstrip("/") + "/")


def declared_keys(params: list[Any]) -> tuple[list[str], bool]:
    """The params.yaml keys of a stage's `params:`, and whether it declares all of params.yaml."""
    keys, whole = [], False
    for entry in params:
        if isinstance(entry, str):
            keys.append(entry)
        elif PARAMS_FILE in entry:
            whole = whole or entry[PARAMS_FILE] is None
            keys += entry[PARAMS_FILE] or []
    return keys, whole


def declares(key: str, declared: list[str]) -> bool:
    """A key is declared by itself or a group above it; a sub-config whose keys are declared one by one
    (`cfg.extract` with `extract.threshold` declared) counts too: the static scan cannot tell which."""
    parts = key.split(".")
    return any(parts[:len(entry)] == entry or entry[:len(parts)] == parts
               for entry in (d.split(".") for d in declared))


@cache
def params_values() -> dict[str, Any]:
    return yaml.safe_load((ROOT / PARAMS_FILE).read_text(encoding="utf-8"))


def path_values(key: str, only: bool = False) -> list[str]:
    """The path strings params.yaml holds under `key` (one for `paths.bags`, five for `paths.reports`);
    with `only`, none unless every value under it is a string (a group of paths, not a settings group)."""
    value: Any = params_values()
    for part in key.split("."):
        value = value.get(part) if isinstance(value, dict) else None
    leaves, todo = [], [value]
    while todo:
        item = todo.pop()
        todo += list(item.values()) if isinstance(item, dict) else []
        if isinstance(item, str):
            leaves.append(item)
        elif only and not isinstance(item, dict):
            return []
    return leaves


def paths_of(stage: dict[str, Any], kind: str) -> set[str]:
    """The paths of a stage's `deps` or `outs` (an out may carry options: `{path: {persist: true}}`)."""
    return {str(next(iter(entry))) if isinstance(entry, dict) else str(entry)
            for entry in stage.get(kind, [])}


def names_own_path(key: str, stage: dict[str, Any]) -> bool:
    """Whether `key` (a `paths.*` entry) holds one of the stage's own deps or outs: dvc.yaml repeats that path
    literally, so the stage definition already tracks it (tests/test_config.py checks the two agree)."""
    values = path_values(key, only=True)  # `extract` holds a path (input_dir) and settings: not a path entry
    return bool(values) and set(values) <= paths_of(stage, "deps") | paths_of(stage, "outs")


def stage_problems(name: str, stage: dict[str, Any], stages: dict[str, Any]) -> list[str]:
    """What `name`'s deps and params miss or hold needlessly, one line each (none when they are right)."""
    problems = []
    deps = [str(dep) for dep in stage.get("deps", [])]
    code_deps = [dep for dep in deps if dep.split("/")[0] in FIRST_PARTY]
    modules = imported_modules(stage_module(stage["cmd"]))
    files = module_files()
    ignored = PLUMBING if name == "params" else PLUMBING | VALIDATION
    used = sorted({str(files[m].relative_to(ROOT)) for m in modules if not is_inert(files[m])} - ignored)
    problems += [f"{name}: imports {path}, which no dep covers"
                 for path in used if not any(covers(dep, path) for dep in code_deps)]
    for dep in code_deps:
        if not any(covers(dep, path) for path in used):
            problems.append(f"{name}: dep {dep} covers no module the stage imports")
        problems += [f"{name}: dep {dep} lies inside dep {other}"
                     for other in code_deps if other != dep and covers(other, dep)]
    if name != "params" and PARAMS_CHECK not in deps:
        problems.append(f"{name}: does not depend on {PARAMS_CHECK} (the params check must run first)")

    declared, whole = declared_keys(stage.get("params", []))
    whole = whole or PARAMS_FILE in deps
    # A key the stage's definition interpolates (`${paths.bags}`) re-runs it when changed, as a param does.
    interpolated = INTERPOLATION.findall(yaml.safe_dump({k: v for k, v in stage.items() if k != "params"}))
    reads = [read for module in sorted(modules) for read in module_reads(module)]
    missing: dict[str, str] = {}
    for read in reads:
        if not whole and (read.key == "" or not (declares(read.key, [*declared, *interpolated])
                                                 or names_own_path(read.key, stage))):
            missing.setdefault(read.key, read.where)
    problems += [f"{name}: reads {key or 'the whole configuration'} ({where}), not in its params"
                 for key, where in missing.items()]
    # A path the code reads that another stage writes: an input, so a dep (else it runs on stale data).
    others = {path: other for other, spec in stages.items() if other != name
              for path in paths_of(spec, "outs")}
    inputs = {path: read.key for read in sorted(reads, key=lambda read: len(read.key))
              for path in path_values(read.key)}  # each path by the longest key that holds it
    problems += [f"{name}: reads {key} = {path}, {others[path]}'s output, which is not a dep"
                 for path, key in sorted(inputs.items()) if path in others and path not in deps]
    problems += [f"{name}: params entry {key} is read by no module the stage imports"
                 for key in declared
                 if not any(read.key == "" or declares(read.key, [key]) for read in reads)]
    return problems


def dvc_stages() -> dict[str, Any]:
    return yaml.safe_load((ROOT / "dvc.yaml").read_text(encoding="utf-8"))["stages"]


def all_problems(stages: dict[str, Any]) -> list[str]:
    return [problem for name, stage in stages.items() for problem in stage_problems(name, stage, stages)]


# --- the tests ---------------------------------------------------------------------------------------------

def test_every_stage_depends_on_the_code_it_imports_and_declares_the_parameters_it_reads() -> None:
    assert all_problems(dvc_stages()) == []


def test_the_scan_sees_each_stages_code_and_parameters() -> None:
    """Guards the check against going blind (a moved entry point, a renamed `cfg`): each stage imports more
    than its own module and reads parameters."""
    for name, stage in dvc_stages().items():
        modules = imported_modules(stage_module(stage["cmd"]))
        assert len(modules) > 3, name
        assert any(module_reads(module) for module in modules), f"{name}: no configuration read found"


STAGES = dvc_stages()
# The params stage composes conf/ by its path, which no scan of configuration reads sees.
UNSCANNED = {("params", "conf")}
# Every dep and every params entry: each one must be needed.
CUTS = [(name, kind, index) for name, stage in STAGES.items() for kind in ("deps", "params")
        for index, entry in enumerate(stage.get(kind, [])) if (name, str(entry)) not in UNSCANNED]


@pytest.mark.parametrize(("name", "kind", "index"), CUTS,
                         ids=[f"{name}-{kind}-{STAGES[name][kind][index]}" for name, kind, index in CUTS])
def test_removing_any_dep_or_params_entry_is_reported(name: str, kind: str, index: int) -> None:
    stages = copy.deepcopy(STAGES)
    removed = stages[name][kind].pop(index)
    new = set(all_problems(stages)) - set(all_problems(STAGES))
    assert new, f"removing {removed!r} from {name}.{kind} went unnoticed"
    assert all(problem.startswith(f"{name}: ") for problem in new)


def test_a_dep_that_covers_nothing_or_lies_inside_another_is_reported() -> None:
    stages = copy.deepcopy(STAGES)
    stages["train"]["deps"] += ["pipeline/learning/models.py", "pipeline/driving"]
    assert set(all_problems(stages)) - set(all_problems(STAGES)) == {
        "train: dep pipeline/learning/models.py lies inside dep pipeline/learning",
        "train: dep pipeline/driving covers no module the stage imports"}


def test_folder_deps_ignore_the_bytecode_python_writes_into_them() -> None:
    """Else whichever stage first imports a module changes the folder's hash, and its neighbours re-run."""
    from dvc.repo import Repo

    with Repo(str(ROOT)) as repo:
        for dep in {dep for stage in STAGES.values() for dep in stage.get("deps", [])
                    if dep.split("/")[0] in FIRST_PARTY and (ROOT / dep).is_dir()}:
            folder, ignored = repo.fs.join(repo.root_dir, dep), repo.dvcignore.is_ignored
            assert ignored(repo.fs, repo.fs.join(folder, "__pycache__", "m.cpython-311.pyc")), dep
            assert not ignored(repo.fs, repo.fs.join(folder, "m.py")), dep


def test_the_import_scan_follows_from_imports_of_modules_and_imports_inside_functions() -> None:
    """`from package import module`, relative imports and an import inside a function count; one under
    `if TYPE_CHECKING:` does not run."""
    tree = ast.parse("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import pipeline.drive\n"
                     "def f():\n    from pipeline.bags import bagio\n"
                     "    from ..labelling.oracle import Oracle\n")
    names = imported_names(tree, "pipeline.driving")
    assert {"pipeline.bags.bagio", "pipeline.labelling.oracle", "pipeline.labelling"} <= names
    assert "pipeline.drive" not in names


def test_the_key_scan_follows_aliases_selects_and_hash_keys() -> None:
    source = ("def run(cfg: DictConfig, other: dict):\n    ex = cfg.extract\n    float(ex.threshold)\n"
              "    OmegaConf.select(cfg, 'acquire.heldout.family')\n"
              "    params_hash(cfg, ['robot', 'world'])\n"
              "    cfg['seed']\n    other.drive\n    plan(cfg)\n    OmegaConf.to_yaml(cfg)\n")
    function = ast.parse(source).body[0]
    assert isinstance(function, ast.FunctionDef)
    keys = {read.key for read in function_reads(function, "m.py")}
    assert keys == {"extract.threshold", "acquire.heldout.family", "robot", "world", "seed", ""}


def test_the_params_check_runs_before_every_other_stage() -> None:
    """`dvc dag` puts the `params` stage (python -m pipeline.params check) upstream of every stage, so a bad
    `dvc exp run -S` value fails before DVC removes any output; the check itself reads all of params.yaml."""
    stages = dvc_stages()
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
