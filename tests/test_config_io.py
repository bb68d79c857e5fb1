"""The one reader of frozen config dataclasses (sumo_net/config_io.py): pure unit tests."""

from __future__ import annotations

import json
import re

import pytest

from env.task.config import EnvConfig
from sumo_net.config_io import from_dict
from train.config import ConfigError, TrainConfig


def test_round_trip_through_json_rebuilds_nested_groups_and_tuples():
    cfg = TrainConfig()
    back = from_dict(TrainConfig, json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg
    assert isinstance(back.env.waypoint_offsets, tuple) and isinstance(back.c2.kappa, tuple)
    assert from_dict(EnvConfig, {"reward": {"goal": 5.0}}).reward.goal == 5.0


@pytest.mark.parametrize(
    ("data", "key", "group"),
    [
        ({"bogus": 1}, "'bogus'", "known config keys: curriculum"),
        ({"ppo": {"n_env": 1}}, "'ppo.n_env'", "known config keys of ppo: n_envs"),
        ({"env": {"reward": {"gol": 1}}}, "'env.reward.gol'", "known config keys of env.reward: rho_long"),
    ],
)
def test_unknown_key_is_one_line_naming_the_file_the_dotted_key_and_the_known_keys(data, key, group):
    with pytest.raises(ConfigError) as info:
        from_dict(TrainConfig, data, where="runs/x/config.json", error=ConfigError)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("runs/x/config.json: unknown config key ")
    assert key in msg and group in msg


def test_a_group_that_is_not_an_object_is_named():
    with pytest.raises(ValueError, match=r"f\.json: env must be a JSON object, got list"):
        from_dict(TrainConfig, {"env": [1]}, where="f.json")
    with pytest.raises(ValueError, match="EnvConfig must be a JSON object, got str"):
        from_dict(EnvConfig, "x")


def test_values_are_still_checked_by_the_dataclass():
    with pytest.raises(ValueError, match="waypoint_offsets needs 5 values"):
        from_dict(EnvConfig, {"waypoint_offsets": [1.0, 2.0]})


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"lookahead": 4.0}, "lookahead must be a whole number, got 4.0"),  # 4.0 == 4 passed __post_init__
        ({"waypoint_offsets": "abcde"}, "waypoint_offsets must be a list of numbers, got 'abcde'"),  # 5 chars
        ({"waypoint_offsets": [2, 5, 10, 15, "25"]}, "waypoint_offsets must be a list of numbers, got"),
        ({"step_length": True}, "step_length must be a number, got True"),  # True > 0
        ({"time_out": "150"}, "time_out must be a number, got '150'"),  # was a TypeError
        ({"path_resolution": None}, "path_resolution must be a number, got None"),
        ({"goal_check": ["position"]}, "goal_check must be a string, got ['position']"),
        ({"reward": {"goal": "2000"}}, "reward.goal must be a number, got '2000'"),
    ],
)
def test_env_config_from_dict_refuses_wrongly_typed_values_by_name(data, message):
    """Before, EnvConfig.from_dict passed these on: some slipped through __post_init__ and broke later."""
    with pytest.raises(ValueError, match=f"^cfg\\.json: {re.escape(message)}"):
        EnvConfig.from_dict(data, where="cfg.json")


def test_well_typed_values_still_load_and_a_train_config_names_the_dotted_key():
    cfg = EnvConfig.from_dict({"time_out": 150, "waypoint_offsets": [2, 5, 10, 15, 25], "ego_v_min": 0})
    assert cfg.time_out == 150 and cfg.waypoint_offsets == (2, 5, 10, 15, 25)  # JSON whole numbers are numbers
    with pytest.raises(ConfigError, match=r"^x\.json: env\.lookahead must be a whole number, got '4'$"):
        from_dict(TrainConfig, {"env": {"lookahead": "4"}}, where="x.json", error=ConfigError)
    with pytest.raises(ConfigError, match=r"^x\.json: c2\.psi_min_speed must be a number or null, got 'x'$"):
        from_dict(TrainConfig, {"c2": {"psi_min_speed": "x"}}, where="x.json", error=ConfigError)


def _merged(base: dict, changed: dict) -> dict:
    """``base`` with the nested ``changed`` values set (a new dict)."""
    out = dict(base)
    for k, v in changed.items():
        out[k] = _merged(base[k], v) if isinstance(v, dict) else v
    return out


def test_settings_added_later_keep_an_older_tables_hash():
    """``junction reproduce`` compares config hashes: the settings added after the table started
    are left out of the hash while they are off, and count as soon as they change anything."""
    import hashlib
    import json

    from train.config import TrainConfig
    from train.reproduce import config_hash

    # the paper's reward and hard switch
    paper = from_dict(TrainConfig, {"env": {"reward": {"moving": 0.0}}, "c1_ramp": 0})

    old = paper.to_dict()
    del old["ppo"]["use_sde"], old["ppo"]["sde_sample_freq"], old["ppo"]["weight_decay"], old["ppo"]["lr_schedule"]
    del old["c1_ramp"], old["oversample_failures"], old["mid_start"], old["obs_noise"], old["env"]["ego_v_min"]
    del old["snapshot_every"], old["env"]["goal_check"], old["env"]["traffic"]
    del old["c2"]["psi_min_speed"], old["env"]["reward"]["moving"], old["env"]["reward"]["moving_speed"]
    old["ppo"]["batch_size"] = 16384  # the whole batch was stored as its number when the table started
    assert config_hash(paper) == hashlib.sha256(json.dumps(old, sort_keys=True).encode()).hexdigest()
    # a smaller batch stored the same 16384 (then too the whole batch): its table's hash holds as well
    small = from_dict(TrainConfig, {"ppo": {"n_envs": 16}, "env": {"reward": {"moving": 0.0}}, "c1_ramp": 0})
    old_small = {**old, "ppo": {**old["ppo"], "n_envs": 16}}
    assert config_hash(small) == hashlib.sha256(json.dumps(old_small, sort_keys=True).encode()).hexdigest()
    sde = from_dict(TrainConfig, {"ppo": {"use_sde": True}})
    assert config_hash(sde) != config_hash(TrainConfig())
    assert config_hash(TrainConfig()) != config_hash(paper)  # the reward for motion and the ramp (defaults) count
    for changed in (
        {"c1_ramp": 5},
        {"oversample_failures": 0.5},
        {"mid_start": 0.25},
        {"obs_noise": 0.1},
        {"ppo": {"weight_decay": 1e-4}},
        {"ppo": {"lr_schedule": "linear"}},
        {"env": {"ego_v_min": 0.0}},
        {"c2": {"psi_min_speed": 1.0}},
        {"env": {"reward": {"moving": 1.0}}},
        {"env": {"reward": {"moving_speed": 2.0}}},
        {"env": {"traffic": "reactive"}},
    ):
        assert config_hash(from_dict(TrainConfig, _merged(paper.to_dict(), changed))) != config_hash(paper)


@pytest.mark.parametrize(
    "bad", [{"moving": float("nan")}, {"moving": "1"}, {"moving_speed": 0.0}, {"moving_speed": float("inf")}]
)
def test_bad_moving_reward_settings_are_refused_by_name(bad):
    from env.task.config import RewardConfig

    with pytest.raises(ValueError, match=r"reward\.moving"):
        RewardConfig(**bad)


@pytest.mark.parametrize("bad", [{"use_sde": "yes"}, {"sde_sample_freq": 0}, {"sde_sample_freq": 2.5}])
def test_bad_gsde_settings_are_refused_by_name(bad):
    from train.config import PPOConfig

    with pytest.raises(ValueError, match=r"ppo\.(use_sde|sde_sample_freq)"):
        PPOConfig(**bad)


@pytest.mark.parametrize(
    "bad",
    [{"weight_decay": -1e-4}, {"weight_decay": float("nan")}, {"weight_decay": "0"}, {"lr_schedule": "cosine"}],
)
def test_bad_regulariser_settings_are_refused_by_name(bad):
    from train.config import PPOConfig

    with pytest.raises(ValueError, match=r"ppo\.(weight_decay|lr_schedule)"):
        PPOConfig(**bad)


def test_baseline_reports_keep_their_hash_while_a_later_env_setting_is_unset():
    """TTC and random drive on the runs' task: a setting added after a table's baselines were
    evaluated leaves their hash alone while unset (as config_hash does), and changes it when set."""
    import hashlib
    import json

    from train.config import TrainConfig
    from train.reproduce import baseline_settings

    # the paper's reward and hard switch
    paper = from_dict(TrainConfig, {"env": {"reward": {"moving": 0.0}}, "c1_ramp": 0})
    for name in ("ttc", "random"):
        settings, digest = baseline_settings(name, paper)
        env = {k: v for k, v in paper.env.to_dict().items() if k not in ("ego_v_min", "goal_check", "traffic")}
        env["reward"] = {k: v for k, v in env["reward"].items() if k not in ("moving", "moving_speed")}
        old = {**settings, "env": env}
        assert digest == hashlib.sha256(json.dumps(old, sort_keys=True).encode()).hexdigest()
        no_reverse = from_dict(TrainConfig, {"env": {"ego_v_min": 0.0, "reward": {"moving": 0.0}}})
        assert baseline_settings(name, no_reverse)[1] != digest
        moving = from_dict(TrainConfig, {"env": {"reward": {"moving": 1.0}}})
        assert baseline_settings(name, moving)[1] != digest
        reactive = from_dict(TrainConfig, {"env": {"traffic": "reactive", "reward": {"moving": 0.0}}})
        assert baseline_settings(name, reactive)[1] != digest


def test_numpy_scalars_are_finite_numbers_and_bools_nans_strings_are_not():
    import numpy as np

    from sumo_net.config_io import is_finite_number

    for good in (1, 2.5, np.float32(0.5), np.float64(3.0), np.int64(7)):
        assert is_finite_number(good), repr(good)
    for bad in (True, np.bool_(True), float("nan"), np.float32("inf"), "1", None, np.array([1.0])):
        assert not is_finite_number(bad), repr(bad)


def test_a_stored_config_without_a_later_setting_reads_it_as_its_old_value(tmp_path, monkeypatch):
    """A ``config.json`` written before a setting existed resumes with the behaviour it was trained
    with, even once the setting's default has changed (here a made-up entry whose old value is not
    the default, so the test shows the old value wins)."""
    import train.config as tc

    monkeypatch.setitem(tc.ADDED_SETTINGS, ("env", "path_resolution"), 0.5)
    data = tc.TrainConfig().to_dict()
    del data["env"]["path_resolution"], data["env"]["reward"]["moving"], data["c1_ramp"]
    path = tmp_path / "config.json"
    path.write_text(json.dumps(data))
    cfg = tc.TrainConfig.load(path)
    assert cfg.env.path_resolution == 0.5 != tc.TrainConfig().env.path_resolution
    assert cfg.env.reward.moving == tc.ADDED_SETTINGS[("env", "reward", "moving")]
    assert cfg.c1_ramp == tc.ADDED_SETTINGS[("c1_ramp",)]
    # a setting the file does hold is read as written
    data["env"]["path_resolution"] = 0.3
    path.write_text(json.dumps(data))
    assert tc.TrainConfig.load(path).env.path_resolution == 0.3


def test_a_config_from_before_the_reward_for_motion_reads_as_the_paper_reward():
    """``tests/data/config-before-reward-for-motion.json`` is the config of a paper's-reward table agent
    (``results/paper-reward/agents/four-way_none_seed0`` until issue 33; commit 15e8300), trained before
    ``env.reward.moving`` existed: it reads as 0 (the paper's reward), not as today's default."""
    from pathlib import Path

    from train.config import TrainConfig

    path = Path(__file__).resolve().parent / "data" / "config-before-reward-for-motion.json"
    stored = json.loads(path.read_text())
    assert "moving" not in stored["env"]["reward"]
    assert TrainConfig.load(path).env.reward.moving == 0.0


def _setting_paths(data: dict, prefix: tuple[str, ...] = ()) -> set[tuple[str, ...]]:
    out = set()
    for key, value in data.items():
        out |= _setting_paths(value, (*prefix, key)) if isinstance(value, dict) else {(*prefix, key)}
    return out


def test_every_setting_added_since_the_oldest_stored_config_has_its_old_value():
    """A setting added to TrainConfig (or to one of its groups) without an ``ADDED_SETTINGS`` entry fails here:
    a config stored before it would load it at today's default instead of the value its run was trained with.
    The reference is the oldest stored config the tree keeps (``tests/data/config-before-reward-for-motion.json``,
    written before the reward for motion existed): every setting of today's TrainConfig is in it or in
    ``ADDED_SETTINGS``, every entry names a setting that exists, and that config loads each setting it lacks at
    the entry's old value."""
    from pathlib import Path

    from train.config import ADDED_SETTINGS, TrainConfig

    path = Path(__file__).resolve().parent / "data" / "config-before-reward-for-motion.json"
    stored = _setting_paths(json.loads(path.read_text()))
    today = _setting_paths(TrainConfig().to_dict())
    assert stored and not stored - today, f"settings gone from TrainConfig: {sorted(stored - today)}"
    undeclared = sorted(today - stored - set(ADDED_SETTINGS))
    assert not undeclared, f"new settings without their old value in train.config.ADDED_SETTINGS: {undeclared}"
    assert set(ADDED_SETTINGS) <= today, f"ADDED_SETTINGS names no setting: {sorted(set(ADDED_SETTINGS) - today)}"
    loaded = TrainConfig.load(path).to_dict()
    for setting, old in ADDED_SETTINGS.items():
        if setting not in stored:
            value = loaded
            for name in setting:
                value = value[name]
            assert value == old, setting


#: Every committed table, with the ``junction reproduce`` arguments that continue it (docs/reproduce.md).
#: The archived tables (the paper's reward, the hard switch, the even kappa, the gated curriculum 2) left
#: the tree in issue 33; commit 15e8300 holds them with their entries here.
COMMITTED_TABLES = {"reproduce": ""}


@pytest.mark.parametrize("table", sorted(COMMITTED_TABLES))
def test_the_committed_tables_continue_with_their_documented_command(table):
    """``junction reproduce`` with the arguments the README gives continues each committed table: its
    record's config hash is the planned base config's (so the record check passes) and every run's
    stored config is the one the command plans for it (so no run is refused or retrained); the main
    table ``reproduce/`` on today's defaults, with no ``--set``. A default changed without moving the
    tables fails here, not in a user's first command."""
    import argparse
    from pathlib import Path

    from train.reproduce import add_parsers, config_hash, plan

    root = Path(__file__).resolve().parents[1]
    out = root / table
    parser = argparse.ArgumentParser()
    add_parsers(parser.add_subparsers())
    runs, _, base = plan(parser.parse_args(["reproduce", "--out", str(out), *COMMITTED_TABLES[table].split()]))
    assert json.loads((out / "reproduce.json").read_text())["config_hash"] == config_hash(base)
    stored = [run for run in runs if (run.run_dir / "config.json").exists()]
    assert len(stored) == len(runs) == (6 if "--methods" in COMMITTED_TABLES[table] else 18)
    for run in stored:
        assert TrainConfig.load(run.run_dir / "config.json") == run.config, run.run_dir.name
    if table == "reproduce":
        assert base == TrainConfig() and config_hash(base) == config_hash(TrainConfig())


def test_a_table_pins_what_none_of_its_methods_reads_at_its_old_value():
    """A table without curriculum 1 keeps curriculum 1's ramp at 0, one without curriculum 2 keeps
    the old kappa: a changed default of one method retrains only that method's runs."""
    import argparse

    from train.reproduce import add_parsers, plan

    parser = argparse.ArgumentParser()
    add_parsers(parser.add_subparsers())

    def base(*args):
        return plan(parser.parse_args(["reproduce", *args]))[2]

    assert base("--methods", "c2").c1_ramp == 0 and base("--methods", "c2").c2.kappa == TrainConfig().c2.kappa
    assert base("--methods", "none,c1").c2.kappa == (0.75, 0.25, -0.25, -0.75)
    assert base("--methods", "none,c1").c1_ramp == TrainConfig().c1_ramp
    assert base("--methods", "none").c1_ramp == 0
    assert base() == TrainConfig()
