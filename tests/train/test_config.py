"""Training config: Table I presets, strict loading from YAML/TOML/JSON, round trips."""

from __future__ import annotations

import json

import pytest

from npc_sdk.errors import ConfigError
from npc_sdk.train.config import PRESETS, TABLE_I_PRESETS, config_from_dict, load_config


def test_presets_match_table_1():
    base, var1, var2, var3 = (PRESETS[k] for k in ("base", "var1", "var2", "var3"))
    assert (base.model.core, base.env.animation_status, base.env.frame_stack) == ("ff", True, 4)
    assert (var1.model.core, var1.env.animation_status, var1.env.frame_stack) == ("ff", False, 4)
    assert (var2.model.core, var2.model.lstm_layers, var2.env.animation_status, var2.env.frame_stack) == (
        "lstm",
        1,
        True,
        8,
    )
    assert (var3.model.core, var3.model.lstm_layers, var3.model.lstm_size, var3.env.frame_stack) == (
        "lstm",
        2,
        128,
        8,
    )
    for name in TABLE_I_PRESETS:  # the paper's curriculum, exactly
        p = PRESETS[name]
        assert p.curriculum.easy_radius == 4.5 and p.curriculum.easy_threshold == 0.5
        assert p.curriculum.hard_threshold == 0.9 and p.curriculum.max_episodes == 6000
        assert p.curriculum.window == 100 and not p.env.route and not p.pretrain.enabled


def test_the_guided_preset_fits_the_papers_budget():
    g = PRESETS["guided"]
    assert g.env.route and g.env.route_props == 3 and g.model.core == "ff" and g.env.frame_stack == 4
    p = g.pretrain
    imitation = p.hard_episodes + p.easy_episodes + p.dagger_rounds * p.dagger_episodes
    assert imitation + g.curriculum.max_episodes <= 6000  # the imitation's episodes count
    assert g.pretrain.replay_coef > 0 and g.curriculum.easy_threshold == 0.5


def test_yaml_toml_json_override_the_preset(tmp_path):
    y = tmp_path / "c.yaml"
    y.write_text("a3c:\n  lr: 0.0003\n  workers: 2\nenv:\n  scene: playground\n")
    c = load_config(y, "var1")
    assert (c.a3c.lr, c.a3c.workers, c.env.scene, c.env.animation_status) == (0.0003, 2, "playground", False)
    t = tmp_path / "c.toml"
    t.write_text("seed = 4\n[curriculum]\nmax_episodes = 100\n")
    c = load_config(t)
    assert (c.seed, c.curriculum.max_episodes, c.preset) == (4, 100, "base")
    j = tmp_path / "c.json"
    j.write_text(json.dumps({"model": {"hidden": 128}}))
    assert load_config(j).model.hidden == 128


@pytest.mark.parametrize(
    ("text", "path", "fragment"),
    [
        ("a3c:\n  learning_rate: 0.1\n", "$.a3c.learning_rate", "unknown key"),
        ("colour: red\n", "$.colour", "unknown key"),
        ("a3c:\n  lr: -1\n", "$.a3c.lr", "is -1"),
        ("a3c:\n  lr: fast\n", "$.a3c.lr", "is the string 'fast'"),
        ("a3c:\n  workers: 1.5\n", "$.a3c.workers", "is the number 1.5"),
        ("a3c:\n  optimizer: sgd\n", "$.a3c.optimizer", "is the string 'sgd'"),
        ("model:\n  core: gru\n", "$.model.core", "is the string 'gru'"),
        ("pretrain:\n  dagger_beta: 1.5\n", "$.pretrain.dagger_beta", "is 1.5"),
        ("pretrain:\n  epochs: 0\n", "$.pretrain.epochs", "is the number 0"),
        ("pretrain:\n  teacher_turn_tolerance: 0\n", "$.pretrain.teacher_turn_tolerance", "is 0"),
        ("pretrain:\n  teacher_route_weight: -0.5\n", "$.pretrain.teacher_route_weight", "is -0.5"),
        ("pretrain:\n  teacher_smooth: 1\n", "$.pretrain.teacher_smooth", "is the number 1"),
        ("env:\n  animation_status: 1\n", "$.env.animation_status", "is the number 1"),
        ("curriculum:\n  hard_threshold: 1.5\n", "$.curriculum.hard_threshold", "is 1.5"),
        ("env: [1, 2]\n", "$.env", "is an array"),
        ("env:\n  prop_layout: heap\n", "$.env.prop_layout", "is the string 'heap'"),
        ("env:\n  prop_codes: [obstacle, crate]\n", "$.env.prop_codes[1]", "is the string 'crate'"),
        ("env:\n  prop_codes: []\n", "$.env.prop_codes", "is empty"),
        ("env:\n  start_anywhere: 1.5\n", "$.env.start_anywhere", "is 1.5"),
        ("env:\n  code_variation: -0.1\n", "$.env.code_variation", "is -0.1"),
        ("preset: var2\n", "$.preset", "cannot be set in a config file"),
    ],
)
def test_strictness_names_file_and_field(tmp_path, text, path, fragment):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_config(f)
    assert e.value.path == path and fragment in str(e.value) and str(f) in str(e.value)


def test_bad_files_and_presets(tmp_path):
    with pytest.raises(ConfigError, match="unknown preset 'var9'"):
        load_config(None, "var9")
    f = tmp_path / "c.ini"
    f.write_text("x=1")
    with pytest.raises(ConfigError, match=r"has suffix '\.ini'"):
        load_config(f)
    f = tmp_path / "c.toml"
    f.write_text("[a3c\n")
    with pytest.raises(ConfigError, match="is not valid TOML"):
        load_config(f)
    f = tmp_path / "c.yaml"
    f.write_text("a3c: [\n")
    with pytest.raises(ConfigError, match="is not valid YAML"):
        load_config(f)
    with pytest.raises(ConfigError, match="cannot be read"):
        load_config(tmp_path / "missing.yaml")


def test_round_trip_through_a_run_directory(tmp_path):
    c = load_config(None, "var3", {"seed": 9, "a3c": {"workers": 1}})
    c.save(tmp_path / "config.json")
    again = config_from_dict(json.loads((tmp_path / "config.json").read_text()))
    assert again == c


def test_yaml_reads_exponents_as_numbers(tmp_path):
    """YAML 1.1 reads 3e-4 as a string; a learning rate written that way must still be a number."""
    f = tmp_path / "lr.yaml"
    f.write_text("a3c:\n  lr: 3e-4\n  entropy_coef: 1E-3\n")
    c = load_config(f)
    assert c.a3c.lr == 3e-4 and c.a3c.entropy_coef == 1e-3
    f.write_text('a3c:\n  lr: "3e-4"\n')  # quoted, it is a string, and an error
    with pytest.raises(ConfigError, match=r"\$\.a3c\.lr"):
        load_config(f)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            {"a3c": {"envs_per_worker": 100000}},
            r"\$\.a3c\.envs_per_worker: is the number 100000 \(expected an integer in \[1, 64\]\)",
        ),
        (
            {"model": {"hidden": 2147483647}},
            r"\$\.model\.hidden: is the number 2147483647 \(expected an integer in \[1, 4096\]\)",
        ),
        ({"env": {"max_range": 1e9}}, r"\$\.env\.max_range: is 1e\+09 \(expected a number > 0 and <= 1000\)"),
    ],
)
def test_config_values_a_machine_cannot_hold_are_refused(override, message):
    from npc_sdk.errors import ConfigError
    from npc_sdk.train.config import load_config

    with pytest.raises(ConfigError, match=message):
        load_config(None, "base", override)


def test_the_shipped_policys_config_loads():
    from importlib import resources

    from npc_sdk.train.config import load_config

    path = resources.files("npc_sdk.policies").joinpath("guided-train.json")
    assert load_config(str(path), "guided").env.route


def test_the_guided_preset_is_the_shipped_policys_recipe():
    """`npc-sdk train --preset guided` with no --config trains what npc_sdk/policies/ shipped."""
    from dataclasses import asdict
    from importlib import resources

    from npc_sdk.train.config import PRESETS, load_config

    path = resources.files("npc_sdk.policies").joinpath("guided-train.json")
    assert asdict(load_config(str(path), "guided")) == asdict(PRESETS["guided"])


def test_the_env_config_defaults_are_the_envs():
    """Each EnvConfig field that NavEnv also takes has NavEnv's default (one source: task_params,
    runtime.contract), so a config that leaves a field out trains the env as built by hand."""
    import dataclasses
    import inspect

    from npc_sdk.sim_reference.env import NavEnv
    from npc_sdk.train.config import EnvConfig

    env_defaults = {
        k: p.default
        for k, p in inspect.signature(NavEnv.__init__).parameters.items()
        if p.default is not p.empty
    }
    shared = [f.name for f in dataclasses.fields(EnvConfig) if f.name in env_defaults]
    for name in ("ticks_per_decision", "max_decisions", "time_limit_factor", "alpha", "max_range"):
        assert name in shared
    config = EnvConfig()

    def value(v):  # a config holds lists where the env takes tuples
        return tuple(v) if isinstance(v, list) else v

    mismatched = {n: getattr(config, n) for n in shared if value(getattr(config, n)) != env_defaults[n]}
    assert mismatched == {}
