"""The committed params.yaml is the composition of conf/, and profiles compose as documented."""

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from pipeline import config
from pipeline.errors import ConfigError


def test_committed_params_equal_composition_of_conf() -> None:
    committed = OmegaConf.to_container(OmegaConf.load(config.PARAMS_FILE))
    composed = OmegaConf.to_container(config.compose())
    assert committed == composed, "params.yaml drifted from conf/: run `python -m pipeline.config`"


@pytest.mark.parametrize("profile", ["tiny", "default", "thesis"])
def test_every_profile_composes(profile: str) -> None:
    cfg = config.compose([f"profile={profile}"])
    assert cfg.acquire.bags > 0
    assert cfg.extract.positions >= 2


def test_tiny_profile_shrinks_the_run() -> None:
    tiny, default = config.compose(["profile=tiny"]), config.compose()
    assert tiny.acquire.bags < default.acquire.bags
    steps = [cfg.train.epochs * cfg.train.steps_per_epoch for cfg in (tiny, default)]
    assert steps[0] < steps[1]


def test_thesis_profile_has_the_final_batch_label_grid() -> None:
    cfg = config.compose(["profile=thesis"])
    assert (cfg.extract.positions, cfg.extract.ranges, cfg.extract.distance) == (31, 5, 4.0)


def test_interpolations_follow_overrides() -> None:
    cfg = config.compose(["acquire.recording_distance=2.5"])
    assert cfg.extract.distance == 2.5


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
