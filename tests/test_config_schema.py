"""The training config's schema (:class:`fitrl.training.config.TrainConfig`): every kind of bad input is one
line naming the key and the value, ``fitrl train`` exits 2 and writes nothing; the schema changes no value
(so no config hash) of the YAML files."""

from __future__ import annotations

import dataclasses
import re
import typing

import pytest
from omegaconf import OmegaConf

from fitrl.cli import main
from fitrl.training.config import (
    ConfigError,
    TrainConfig,
    config_dir,
    config_hash,
    load_config,
    load_saved_config,
    merge_overrides,
    to_container,
    validate_config,
)

NAMED = sorted(p.stem for p in config_dir().glob("*.yaml"))


@pytest.mark.parametrize("override, pattern", [
    # unknown key
    ("nope=1", r"unknown config key 'nope' \(from the overrides\); see configs/default\.yaml"),
    ("collection.warmup_two_phase.nope=1", r"unknown config key 'collection\.warmup_two_phase\.nope'"),
    # wrong type (strict: no 3 -> true, no '5' -> 5, no 1.5 -> 1, no true -> 1)
    ("eval.at_start=3", r"eval\.at_start=3: expected true or false \(from the overrides\)"),
    ("seed='5'", r"seed='5': expected an integer >= 0"),
    ("eval.trials=1.5", r"eval\.trials=1\.5: expected an integer >= 0"),
    ("utd=true", r"utd=True: expected a number in \(0\.0, inf\]"),
    ("logger.project=12", r"logger\.project=12: expected a string"),
    ("fit.range_mm=[-0.04,x]", r"fit\.range_mm=\[-0\.04, 'x'\]: expected a list of numbers"),
    ("loss=3", r"loss=3: expected a mapping of loss\.\* keys"),
    ("network.batch_per_task=big", r"network\.batch_per_task='big': expected an integer >= 1 \(or null\)"),
    ("loss.target_entropy=high", r"loss\.target_entropy='high': expected a number or auto"),
    # value out of range (declared on the schema fields, checked by validate_config)
    ("loss.gamma=1.5", r"loss\.gamma=1\.5: expected a number in \[0\.0, 1\.0\]"),
    ("collection.num_envs=0", r"collection\.num_envs=0: expected an integer >= 1"),
    ("fit.range_mm=[-0.04,0.3]", r"fit\.range_mm=0\.3: expected a number in \[-0\.1, 0\.1\]"),
    ("selector.floor=0.9", r"selector\.floor=0\.9: expected a number in \(0\.0, 0\.5\]"),
    # a choice not in its list
    ("algo=ppo", r"algo='ppo': expected one of mtsac, sac, dr, mdrl"),
    ("env.episode.axial_reward_exempt=rim", r"env\.episode\.axial_reward_exempt='rim': expected one of "
                                            r"interference, past_rim"),
    ("device=tpu", r"device='tpu': expected one of cpu, cuda, auto"),
])
def test_each_kind_of_bad_value_is_one_line_exit_2_nothing_written(override, pattern, tmp_path, capsys):
    run = tmp_path / "run"
    capsys.readouterr()
    assert main(["train", "--config", "tiny", "--run-dir", str(run), override]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1, err
    assert lines[0].startswith("fitrl train: error: ") and re.search(pattern, lines[0]), lines[0]
    assert list(tmp_path.iterdir()) == []


def test_a_bad_key_in_a_config_file_names_the_file(tmp_path, capsys):
    f = tmp_path / "mine.yaml"
    f.write_text("loss:\n  pcgrad: sometimes\n")
    with pytest.raises(ConfigError, match=r"^loss\.pcgrad='sometimes': expected true or false \(from config mine\.yaml\)$"):
        load_config(str(f))
    f.write_text("loss:\n  pcgard: true\n")
    with pytest.raises(ConfigError, match=r"^unknown config key 'loss\.pcgard' \(from config mine\.yaml\)"):
        load_config(str(f))


@pytest.mark.parametrize("name", NAMED)
def test_the_schema_changes_no_value_of_the_yaml(name):
    """The typed config holds exactly the plain YAML merge's values and types (``utd: 1`` stays an int),
    so its hash is the one computed before the schema existed."""
    plain = OmegaConf.load(config_dir() / "default.yaml")
    if name != "default":
        plain = OmegaConf.merge(plain, OmegaConf.load(config_dir() / f"{name}.yaml"))
    typed = load_config(name)
    assert OmegaConf.get_type(typed) is TrainConfig
    assert to_container(typed) == OmegaConf.to_container(plain)
    assert config_hash(typed) == config_hash(OmegaConf.to_container(plain))
    validate_config(typed)


def test_numbers_keep_their_type():
    cfg = load_config("tiny", ["utd=1", "loss.gamma=0.9"])
    assert type(cfg.utd) is int and type(cfg.loss.gamma) is float
    with pytest.raises(Exception):
        cfg.utd = "fast"  # the typed config refuses a bad assignment too
    assert load_config("tiny", ["loss.target_entropy=-3"]).loss.target_entropy == -3


def test_schema_and_default_yaml_have_the_same_keys(tmp_path, monkeypatch):
    def keys(cls, prefix=""):
        hints, out = typing.get_type_hints(cls), set()
        for f in dataclasses.fields(cls):
            t = hints[f.name]
            out |= keys(t, f"{prefix}{f.name}.") if dataclasses.is_dataclass(t) else {f"{prefix}{f.name}"}
        return out

    def yaml_keys(d, prefix=""):
        out = set()
        for k, v in d.items():
            out |= yaml_keys(v, f"{prefix}{k}.") if isinstance(v, dict) and k != "variation_overrides" else {
                f"{prefix}{k}"}
        return out

    default = OmegaConf.to_container(OmegaConf.load(config_dir() / "default.yaml"))
    assert keys(TrainConfig) == yaml_keys(default)
    # a default.yaml without a key the schema has is refused at load, naming the key
    cfgs = tmp_path / "configs"
    cfgs.mkdir()
    del default["loss"]["tau"]
    (cfgs / "default.yaml").write_text(OmegaConf.to_yaml(default))
    monkeypatch.setenv("FITRL_CONFIG_DIR", str(cfgs))
    assert config_dir() == cfgs
    with pytest.raises(ConfigError, match=r"config default\.yaml sets no value for loss\.tau"):
        load_config(None)


def test_the_open_mapping_merges_across_files_and_overrides(tmp_path):
    f = tmp_path / "var.yaml"
    f.write_text("env:\n  variation_overrides:\n    friction: [0.1, 0.3]\n")
    cfg = load_config(str(f), ["env.variation_overrides.grasp=[0.0, 0.001]"])
    assert to_container(cfg.env.variation_overrides) == {"friction": [0.1, 0.3], "grasp": [0.0, 0.001]}


def test_an_untyped_config_is_checked_by_the_schema_too():
    plain = OmegaConf.create(to_container(load_config("tiny")))
    validate_config(plain)
    plain.eval.at_start = 3  # no schema on a plain DictConfig: validate_config still refuses it
    with pytest.raises(ConfigError, match=r"eval\.at_start=3: expected true or false"):
        validate_config(plain)
    with pytest.raises(ConfigError, match=r"eval\.at_start=3"):
        merge_overrides(plain, ["seed=1"])


def test_a_saved_config_is_checked_like_any_other(tmp_path):
    f = tmp_path / "config.yaml"
    f.write_text(OmegaConf.to_yaml(load_config("tiny")).replace("frames: 5", "frames: five"))
    with pytest.raises(ConfigError, match=rf"env\.frames='five': expected an integer >= 1 \(from {re.escape(str(f))}\)"):
        load_saved_config(f)
    f.write_text(OmegaConf.to_yaml(load_config("tiny")))
    assert to_container(load_saved_config(f, ["device=cpu"])) == to_container(load_config("tiny", ["device=cpu"]))


def test_types_at_the_merge_ranges_at_validation():
    """A value of the right type passes the merge; its range is the validation's (one place each)."""
    cfg = load_config("tiny", ["loss.gamma=1.5"])  # a number: accepted by the schema …
    with pytest.raises(ConfigError, match=r"loss\.gamma=1\.5"):  # … refused by the range check
        validate_config(cfg)


@pytest.mark.parametrize("overrides", [["algo=sac"], ["loss.pcgrad=false"], ["tasks=[T1]"]])
def test_the_fused_update_without_pcgrad_over_tasks_is_refused_before_anything_is_written(overrides, tmp_path,
                                                                                        capsys):
    validate_config(load_config("tiny", ["loss.update_path=fused"]))
    run = tmp_path / "run"
    capsys.readouterr()
    assert main(["train", "--config", "tiny", "--run-dir", str(run), "loss.update_path=fused", *overrides]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(r"loss\.update_path='fused': it needs PCGrad over more than one task.*"
                                       r"use loss\.update_path=reference", err[0]), err
    assert list(tmp_path.iterdir()) == []
