"""The committed params.yaml is the composition of conf/, profiles compose as documented, and a wrong
value is refused when the configuration is loaded."""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from pipeline import params as params_stage
from pipeline.runtime import config
from pipeline.runtime.errors import ConfigError


def test_committed_params_equal_composition_of_conf() -> None:
    committed = OmegaConf.to_container(OmegaConf.load(config.PARAMS_FILE))
    composed = OmegaConf.to_container(config.compose())
    assert committed == composed, "params.yaml drifted from conf/: run `python -m pipeline.params`"


@pytest.mark.parametrize("profile", ["tiny", "default", "thesis"])
def test_every_profile_composes(profile: str) -> None:
    cfg = config.compose([f"profile={profile}"])
    assert cfg.acquire.bags > 0
    assert cfg.grid.positions >= 2


def test_tiny_profile_shrinks_the_run() -> None:
    tiny, default = config.compose(["profile=tiny"]), config.compose()
    assert tiny.acquire.bags < default.acquire.bags
    steps = [cfg.train.epochs * cfg.train.steps_per_epoch for cfg in (tiny, default)]
    assert steps[0] < steps[1]


def test_thesis_profile_has_the_final_batch_label_grid() -> None:
    cfg = config.compose(["profile=thesis"])
    assert (cfg.grid.positions, cfg.grid.ranges, cfg.grid.distance) == (31, 5, 4.0)


def test_interpolations_follow_overrides() -> None:
    cfg = config.compose(["acquire.recording_distance=2.5", "paths.bags=/elsewhere/bags"])
    assert cfg.grid.distance == 2.5
    assert cfg.extract.input_dir == "/elsewhere/bags"  # extract reads the acquire stage's bags by default


def _flat(tree: dict[str, object], prefix: str = "") -> dict[str, object]:
    flat: dict[str, object] = {}
    for key, value in tree.items():
        flat.update(_flat(value, f"{prefix}{key}.") if isinstance(value, dict) else {f"{prefix}{key}": value})
    return flat


def test_dvc_yaml_paths_are_the_paths_group() -> None:
    """dvc.yaml names the stages' files literally (DVC needs them there), the stages read them from the
    `paths` group: every dep and out under data/ and reports/ must be a value of the group, and every
    value of the group a dep or out (but the compare documents, which no stage writes)."""
    stages = yaml.safe_load((config.PROJECT_ROOT / "dvc.yaml").read_text())["stages"]
    in_dvc = set()
    for stage in stages.values():
        for entry in [*stage.get("deps", []), *stage.get("outs", [])]:
            path = entry if isinstance(entry, str) else next(iter(entry))
            if path.split("/")[0] in ("data", "reports"):
                in_dvc.add(path)
    paths = OmegaConf.to_container(config.compose().paths)
    assert isinstance(paths, dict)
    in_paths = {key: value for key, value in _flat(paths).items()}
    assert in_dvc - set(in_paths.values()) == set(), "dvc.yaml names a path the `paths` group lacks"
    untracked = {key for key, value in in_paths.items() if value not in in_dvc}
    assert untracked == {"report.compare_markdown", "report.compare_latex"}, "a path no dvc.yaml stage names"


def test_stage_paths_fixture_moves_every_path(stage_paths: list[str], tmp_path: Path) -> None:
    paths = OmegaConf.to_container(config.compose(stage_paths).paths)
    assert isinstance(paths, dict)
    values = _flat(paths).values()
    assert values and all(Path(str(value)).is_relative_to(tmp_path) for value in values)


def test_overrides_compose_conf_and_no_overrides_read_params(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("seed: 123\n")
    assert config.load([], params_file=params).seed == 123
    assert config.load(["seed=5"], params_file=params).seed == 5


def test_bad_override_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="cannot compose"):
        config.compose(["world=no_such_world"])


def test_missing_params_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found"):
        config.load([], params_file=tmp_path / "absent.yaml")


def test_params_hash_depends_only_on_named_groups() -> None:
    base = config.compose()
    other_lr = config.compose(["train.lr=0.001"])
    other_world = config.compose(["world=sparse"])
    groups = ["seed", "world", "acquire"]
    assert config.params_hash(base, groups) == config.params_hash(other_lr, groups)
    assert config.params_hash(base, groups) != config.params_hash(other_world, groups)


# --- validation when the configuration is loaded (issue 13.8) ---

def _stage_command(*overrides: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pipeline.train", *overrides], cwd=config.PROJECT_ROOT,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(("override", "shown"), [
    ("train.lr=oops", "train.lr = 'oops'"),
    ("train.epochs=abc", "train.epochs = 'abc'"),
    ("train.lr=", "train.lr = ''"),
    ("train.epochs=-1", "train.epochs = -1"),  # a negative count
    ("controller.memory.threshold=1.5", "controller.memory.threshold = 1.5"),  # a probability > 1
    ("train.seed=-1", "train.seed = -1: expected a number >= 0"),  # null in conf/: any kind, still ranged
])
@pytest.mark.faults
def test_bad_value_on_the_command_line_is_one_line_and_exit_1(override: str, shown: str) -> None:
    result = _stage_command(override, "train.device=cpu")
    assert result.returncode == 1, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("train: error:") and shown in lines[0], result.stderr
    assert "expected" in lines[0]


def test_committed_params_yaml_validates() -> None:
    assert config.load([]).seed == config.compose().seed


@pytest.mark.parametrize("choice", sorted(  # `experiment` is in no defaults list: its options are appended
    f"{'+' * (path.parent.name == 'experiment')}{path.parent.name}={path.stem}"
    for path in config.CONF_DIR.glob("*/*.yaml")))
def test_every_option_of_every_group_validates(choice: str) -> None:
    config.composed([choice])


@pytest.mark.parametrize(("overrides", "message"), [
    (["train.epochs=2.5"], "train.epochs = 2.5: expected an integer"),
    (["train.augment.flip=1"], "train.augment.flip = 1: expected true or false"),
    (["drive.families=[sparse,3]"], "drive.families[1] = 3: expected a string"),
    (["train.lr=0"], "train.lr = 0: expected a number > 0"),
    (["evaluate.roc_cells=[[0,-2]]"], "evaluate.roc_cells[0][1] = -2: expected an integer >= 0"),
    (["controller=v1", "controller.max_detour_deg=wide"], "controller.max_detour_deg = 'wide'"),  # v1's key
    (["+acquire.mixed.sparse={bags:-3}"], "acquire.mixed.sparse.bags = -3: expected a number >= 0"),
    (["drive.prototype.floor_frames=0"], "drive.prototype.floor_frames = 0: expected an integer >= 1"),
])
@pytest.mark.faults
def test_wrong_type_or_range_is_a_config_error_naming_key_and_value(overrides: list[str], message: str
                                                                   ) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        config.load(overrides)


def test_valid_values_of_the_right_kind_pass() -> None:
    cfg = config.load(["train.lr=1", "+acquire.mixed.sparse={bags:150,obstacle_count:[4,6]}"])
    assert cfg.train.lr == 1 and cfg.acquire.mixed.sparse.bags == 150


@pytest.mark.faults
def test_bad_params_yaml_names_the_file_key_and_value(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text(config.PARAMS_FILE.read_text().replace("\n  lr: ", "\n  lr: oops #"))
    with pytest.raises(ConfigError, match=re.escape(f"{params}: train.lr = 'oops': expected a number")):
        config.load([], params_file=params)
    params.write_text("train: {lr: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML") as error:
        config.load([], params_file=params)
    assert "\n" not in str(error.value)


def test_a_key_added_to_conf_is_checked_without_a_schema_edit(tmp_path: Path) -> None:
    conf = tmp_path / "conf"
    shutil.copytree(config.CONF_DIR, conf)
    with (conf / "train" / "default.yaml").open("a") as handle:
        handle.write("\nwarmup_batches: 10\n")
    cfg = config.compose(["train.warmup_batches=ten"], conf_dir=conf)
    with pytest.raises(ConfigError, match=re.escape("train.warmup_batches = 'ten': expected an integer")):
        config.validate(cfg, "test", conf_dir=conf)
    config.validate(config.compose(["train.warmup_batches=20"], conf_dir=conf), "test", conf_dir=conf)


@pytest.mark.faults
def test_recomposing_params_refuses_to_write_an_invalid_one(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("seed: 1\n")
    monkeypatch.setattr(config, "PARAMS_FILE", params)
    with pytest.raises(SystemExit) as exited:
        params_stage.main(["train.lr=oops"])
    assert exited.value.code == 1 and params.read_text() == "seed: 1\n"
    assert "params: error:" in capsys.readouterr().err
    params_stage.main(["train.lr=0.0005"])
    assert OmegaConf.load(params).train.lr == 0.0005


def test_check_stage_writes_the_same_marker_for_any_valid_params(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        stage_paths: list[str]) -> None:
    params, marker = tmp_path / "params.yaml", tmp_path / "reports" / "params" / "valid.json"
    monkeypatch.setattr(config, "PARAMS_FILE", params)  # the params file is the stage's input, not a path
    written = []
    for lr in ("0.001", "0.0004"):
        params.write_text(OmegaConf.to_yaml(config.compose([*stage_paths, f"train.lr={lr}"])))
        params_stage.main(["check"])
        written.append(marker.read_bytes())
    assert written[0] == written[1] and json.loads(written[0])["valid"] is True
    marker.unlink()
    params.write_text(OmegaConf.to_yaml(config.compose([*stage_paths, "train.lr=oops"])))
    with pytest.raises(SystemExit) as exited:
        params_stage.main(["check"])
    assert exited.value.code == 1 and not marker.exists()
    err = capsys.readouterr().err
    assert "params: error:" in err and "train.lr = 'oops'" in err
