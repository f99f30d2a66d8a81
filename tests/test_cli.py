"""The npc-sdk command line: help, version, anim validate and anim simulate."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from npc_sdk import __version__
from npc_sdk.cli import main


def test_help_and_version(capsys):
    assert main([]) == 0
    assert "anim validate FILE" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"npc-sdk {__version__}"
    with pytest.raises(SystemExit):
        main(["anim", "simulate", "--help"])
    assert "--commands" in capsys.readouterr().out


def test_validate_ok_and_error(tmp_path, capsys, default_document):
    good = tmp_path / "good.json"
    good.write_text(json.dumps(default_document))
    assert main(["anim", "validate", str(good)]) == 0
    assert capsys.readouterr().out.startswith(f"OK: {good}")
    default_document["states"][5]["events"][0]["time"] = 1.2
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(default_document))
    assert main(["anim", "validate", str(bad)]) == 1
    err = capsys.readouterr().err
    assert f"{bad}: $.states[5].events[0].time: is 1.2" in err
    assert "Traceback" not in err


def test_simulate_shows_a_jump(capsys):
    assert main(["anim", "simulate", "--commands", "0,0,4,0", "--dt", "0.02", "--summary"]) == 0
    out = capsys.readouterr().out
    segments = [line.split()[-1] for line in out.splitlines() if line.startswith("  ")]
    assert segments == ["walk", "jump_takeoff", "jump_air", "fall", "land", "idle"]
    # Held 0.5 s per command: the jump command starts at 1.0 s, the impulse comes 0.2 s later.
    assert "jump impulses at: 1.200 s; highest z 0.600 m" in out


def test_simulate_table_names_and_plot(tmp_path, capsys):
    png = tmp_path / "timeline.png"
    assert (
        main(["anim", "simulate", "--commands", "forward,jump_forward", "--plot", str(png), "--every", "5"])
        == 0
    )
    out = capsys.readouterr().out
    assert "jump_forward_air" in out and "t (s)" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_bad_arguments(capsys):
    with pytest.raises(SystemExit) as e:
        main(["anim", "simulate", "--commands", "0,fly"])
    assert e.value.code == 2
    assert "'fly' is not a command" in capsys.readouterr().err
    assert main(["anim", "simulate", "--commands", "9"]) == 1
    assert "command 9 out of range" in capsys.readouterr().err
    assert main(["anim", "simulate", "--commands", "0", "--param", "jump_height=-1"]) == 1
    assert "--param: $.jump_height: is -1" in capsys.readouterr().err


def test_console_script_entry_point():
    out = subprocess.run([sys.executable, "-m", "npc_sdk.cli", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and __version__ in out.stdout


def test_scene_generate_validate_render(tmp_path, capsys):
    out = tmp_path / "small.json"
    assert main(["scene", "generate", "--size", "120", "--height", "20", "--seed", "3", "-o", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    assert main(["scene", "validate", str(out)]) == 0
    assert "120 x 120 x 20 m" in capsys.readouterr().out
    png = tmp_path / "small.png"
    assert main(["scene", "render", str(out), "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    ep_png, ep_json = tmp_path / "ep.png", tmp_path / "ep.json"
    assert (
        main(
            [
                "scene",
                "render",
                "playground",
                "--episode",
                "greedy",
                "--difficulty",
                "easy",
                "--seed",
                "2",
                "-o",
                str(ep_png),
                "--save-episode",
                str(ep_json),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "episode: easy task, seed 2" in text and ep_png.exists()
    record = json.loads(ep_json.read_text())
    assert record["points"][0][3] == -1 and len(record["points"]) == record["decisions"] + 1
    assert (
        main(["scene", "render", "playground", "--episode", str(ep_json), "-o", str(tmp_path / "again.png")])
        == 0
    )


def test_scene_errors(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "npc-sdk/scene"}))
    assert main(["scene", "validate", str(bad)]) == 1
    assert f"{bad}: $.version: is missing" in capsys.readouterr().err
    assert main(["scene", "render", "playground", "--episode", "wander", "-o", str(tmp_path / "x.png")]) == 1
    assert "not a built-in agent" in capsys.readouterr().err


def test_a_flag_and_its_config_field_share_their_bound(capsys):
    """--seed, --props, --workers, --obstacles and --episodes refuse what their config fields refuse:
    the bound is the field's own (its metadata), read by dotted path."""
    from npc_sdk.errors import ConfigError
    from npc_sdk.train.config import bound, load_config

    for argv, key in (
        (["eval", "--agent", "astar", "--seed"], "seed"),
        (["play", "--seed"], "seed"),
        (["scene", "generate", "-o", "x.json", "--seed"], "seed"),
        (["eval", "--agent", "astar", "--props"], "env.route_props"),
        (["eval", "--agent", "astar", "--obstacles"], "env.random_obstacles"),
        (["train", "--workers"], "a3c.workers"),
        (["train", "--episodes"], "curriculum.max_episodes"),
    ):
        with pytest.raises(SystemExit) as e:
            main([*argv, str(bound(key) + 1)])
        assert e.value.code == 2
        lo = 1 if key in ("a3c.workers", "curriculum.max_episodes") else 0
        assert f"is outside [{lo}, {bound(key)}]" in capsys.readouterr().err, argv
        *sections, name = key.split(".")
        over: dict = {name: bound(key) + 1}
        for section in reversed(sections):
            over = {section: over}
        field_lo = 0 if name == "workers" else lo  # workers 0 in a config: one per core
        with pytest.raises(ConfigError) as err:
            load_config(None, "base", over)
        assert f"$.{key}" in str(err.value) and f"[{field_lo}, {bound(key)}]" in str(err.value)
    assert (bound("seed"), bound("env.route_props"), bound("a3c.workers")) == (2**31 - 1, 16, 256)
    with pytest.raises(KeyError, match="no range"):
        bound("env.scene")


def test_play_refuses_bad_flag_values(capsys):
    cases = {
        ("--npcs", "0"): "0 is outside [1, 64]",
        ("--npcs", "x"): "'x' is not an integer",
        ("--seed", "-1"): "-1 is outside [0, 2147483647]",
        ("--props", "99"): "99 is outside [0, 16]",
    }
    for flags, message in cases.items():
        with pytest.raises(SystemExit) as e:
            main(["play", *flags])
        assert e.value.code == 2
        assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["scene", "generate", "--size", "40", "-o", "x.json"], "40 is outside [80, 1000]"),
        (["scene", "generate", "--size", "nan", "-o", "x.json"], "nan is outside [80, 1000]"),
        (["scene", "generate", "--size", "20000", "-o", "x.json"], "20000 is outside [80, 1000]"),
        (["scene", "generate", "--seed", "-1", "-o", "x.json"], "-1 is outside [0, 2147483647]"),
        (["eval", "--agent", "astar", "--episodes", "0"], "0 is outside [1, 100000]"),
        (["eval", "--agent", "astar", "--episodes", "-1"], "-1 is outside [1, 100000]"),
        (["train", "--max-minutes", "nan"], "nan is outside (0, 1e+06]"),
        (["train", "--max-minutes", "-1"], "-1 is outside (0, 1e+06]"),
        (["anim", "simulate", "--commands", "0", "--tail", "inf"], "inf is outside [0, 600]"),
        (["anim", "simulate", "--commands", "0", "--hold", "1e12"], "1e+12 is outside (0, 600]"),
        (["play", "--seconds", "0"], "0 is outside (0, 3600]"),
    ],
)
def test_bad_flag_values_are_refused_with_their_range(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"\xff\xfe\x00binary", "is not UTF-8 text (byte 0)"),
        (b'{"format": NaN}', "NaN is not a JSON number"),
        (b'{"format": 1, "format": 2}', "duplicate key 'format' in one object"),
        (b"[" * 5000 + b"]" * 5000, "nests deeper than 64 levels"),
        (b'{"version": ' + b"9" * 5000 + b"}", "Exceeds the limit (4300 digits)"),
        (b'{"version": 1e999}', "1e999 is beyond the range of a double"),
    ],
)
@pytest.mark.parametrize("command", ["scene", "anim"])
def test_bad_documents_are_one_line_errors(tmp_path, capsys, command, content, message):
    """Undecodable, non-strict or pathological JSON: a one-line error naming the file, no traceback."""
    bad = tmp_path / "bad.json"
    bad.write_bytes(content)
    assert main([command, "validate", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"npc-sdk: error: {bad}: ") and message in err and "Traceback" not in err


def test_scene_bounds_and_the_envs_own_checks(tmp_path, capsys):
    """A scene too large to build is refused by its document; a spawn region with no open ground is
    refused by `scene validate`, which runs the env's checks."""
    from npc_sdk.sim_reference.scene import MAX_SIZE

    doc = {
        "format": "npc-sdk/scene",
        "version": 1,
        "metadata": {"name": "t", "size": [10000, 40], "height": 10},
        "ground": {"z": 0},
        "objects": [],
    }
    f = tmp_path / "big.json"
    f.write_text(json.dumps(doc))
    assert main(["scene", "validate", str(f)]) == 1
    assert f"$.metadata.size[0]: is 10000 (expected a number in [1, {MAX_SIZE:g}])" in capsys.readouterr().err
    doc["metadata"]["size"] = [40, 40]
    doc["objects"] = [
        {"type": "wall", "id": "block", "footprint": [[0, 0], [10, 0], [10, 10], [0, 10]], "top": 3.0}
    ]
    doc["spawns"] = [{"min": [1, 1], "max": [9, 9]}, {"min": [20, 20], "max": [30, 30]}]
    f.write_text(json.dumps(doc))
    assert main(["scene", "validate", str(f)]) == 1
    err = capsys.readouterr().err
    assert f"{f}: $.spawns[0]: holds no open ground" in err
    # npc-sdk train runs the same checks on a scene file before any worker starts: one line naming it.
    args = ["train", "--scene", str(f), "--out", str(tmp_path / "run"), "--episodes", "2", "--no-progress"]
    assert main(args) == 1
    assert f"npc-sdk: error: {f}: $.spawns[0]: holds no open ground" in capsys.readouterr().err
    doc["spawns"] = doc["spawns"][1:]
    f.write_text(json.dumps(doc))
    assert main(["scene", "validate", str(f)]) == 0
    assert "open ground cells in 1 spawn regions" in capsys.readouterr().out


def test_a_corrupt_config_on_resume_is_a_one_line_error(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_bytes(b'{"preset": "base", "seed": 0,')
    assert main(["train", "--out", str(run), "--resume"]) == 1
    err = capsys.readouterr().err
    assert (
        err.startswith(f"npc-sdk: error: {run / 'config.json'}: $: is not valid JSON")
        and "Traceback" not in err
    )


def test_output_paths_that_cannot_be_written_are_one_line_errors(tmp_path, capsys):
    """A file where a folder goes, a folder given for a picture: one line naming the path."""
    a_file = tmp_path / "taken"
    a_file.write_text("x")
    cases = [
        ["scene", "generate", "--size", "80", "-o", str(a_file / "city.json")],
        ["scene", "render", "playground", "-o", str(tmp_path)],
        ["anim", "simulate", "--commands", "forward", "--plot", str(tmp_path)],
    ]
    for argv in cases:
        assert main(argv) == 1, argv
        err = capsys.readouterr().err
        assert err.startswith("npc-sdk: error: ") and "cannot be written or read" in err, (argv, err)
        assert err.count("\n") == 1 and "Traceback" not in err


def test_a_base_install_names_the_extra(tmp_path):
    """Without the training extra (torch blocked here), eval says what to install instead of a traceback."""
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "from npc_sdk.cli import main\n"
        f"sys.exit(main(['eval', {str(tmp_path)!r}]))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr
    assert (
        run.stderr.strip()
        == "npc-sdk: error: eval needs torch, which is not installed: pip install 'npc-sdk[train]'"
    )


def test_the_extra_named_is_the_one_the_package_metadata_lists():
    """The extra named for a missing module comes from the installed package's requirements."""
    import importlib.metadata

    from npc_sdk.cli import _extra_of

    for req in importlib.metadata.requires("npc-sdk"):
        if 'extra == "' in req and 'extra == "all"' not in req and 'extra == "dev"' not in req:
            name = req.split(";")[0].split(">")[0].split("=")[0].strip()
            module = {"pyyaml": "yaml"}.get(name, name)
            assert _extra_of(module) == req.split('extra == "')[1].rstrip('"'), req
    assert (_extra_of("yaml"), _extra_of("cffi"), _extra_of("not_a_module")) == ("train", "capi", "all")


def test_the_help_lists_every_subcommand_once_from_the_command_table():
    """The epilog of `npc-sdk --help` is made from COMMANDS: it names every subcommand (and every scene
    and anim one) and nothing else, and the top level does not list them a second time."""
    from npc_sdk.cli import COMMANDS, EPILOG, build_parser

    def subparsers(parser):
        return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))

    parser = build_parser()
    commands = set()
    for name, sub in subparsers(parser).choices.items():
        inner = [a for a in sub._actions if isinstance(a, argparse._SubParsersAction)]
        commands |= {f"{name} {child}" for child in inner[0].choices} if inner else {name}
    assert {c.name for c in COMMANDS} == commands
    listed = [line[2:] for line in EPILOG.splitlines() if line.startswith("  ")]
    assert len(listed) == len(COMMANDS)
    for command, line in zip(COMMANDS, listed, strict=True):
        assert line.startswith(command.usage) and line.endswith(command.summary)
        assert line.split()[: len(command.name.split())] == command.name.split()
    assert subparsers(parser)._choices_actions == []  # listed once, in the epilog
    scene = subparsers(subparsers(parser).choices["scene"])  # a group lists its subcommands
    assert {a.dest: a.help for a in scene._choices_actions}["validate"] == "check a scene document"


def test_plot_puts_test_curves_on_one_figure(tmp_path, capsys):
    """`npc-sdk plot` takes eval results too: the policy and A* on the same episodes, one figure."""
    for name, agent, wins in (("p", "policy", [1, 0, 1, 1]), ("a", "astar", [1, 1, 1, 1])):
        (tmp_path / name).mkdir()
        result = {"agent": agent, "preset": "base", "difficulty": "easy", "success_rate": sum(wins) / 4}
        (tmp_path / name / "eval.json").write_text(json.dumps({**result, "successes": wins}))
    out = tmp_path / "tests.png"
    assert main(["plot", str(tmp_path / "p"), str(tmp_path / "a" / "eval.json"), "-o", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "bad.json").write_text("{}")
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "eval.json").write_text("{}")
    assert main(["plot", str(tmp_path / "b"), "-o", str(out)]) == 1
    assert "not an npc-sdk eval result" in capsys.readouterr().err


def test_scene_generate_a_level_kind_and_render_its_floors(tmp_path, capsys):
    from npc_sdk.cli import LEVEL_KINDS
    from npc_sdk.sim_reference import levels

    assert tuple(levels.LEVEL_KINDS) == LEVEL_KINDS  # the CLI's list, kept without importing the sim
    out = tmp_path / "rooms.json"
    assert main(["scene", "generate", "--kind", "rooms", "--seed", "3", "-o", str(out)]) == 0
    assert json.loads(out.read_text()) == levels.level_document("rooms", 3)
    assert main(["scene", "validate", str(out)]) == 0
    png = tmp_path / "floors.png"
    assert main(["scene", "render", "compound:2", "--floors", "-o", str(png)]) == 0
    assert png.stat().st_size > 10_000
    assert main(["scene", "render", "compound:2", "--floors", "--episode", "greedy", "-o", str(png)]) == 2
    assert "--floors draws no episode" in capsys.readouterr().err


def test_anim_validate_says_when_a_graph_never_accepts_a_command(tmp_path, capsys):
    """Every state locked and 1e-9 s long, cycling on `finished`: the document is valid, but no
    command is ever accepted, and `anim validate` says so (exit 1)."""
    states = [
        {"name": n, "clip": n.upper(), "duration": 1e-9, "loop": False, "interruptible": False} for n in "ab"
    ]
    doc = {
        "format": "npc-sdk/anim-graph",
        "version": 1,
        "name": "stuck",
        "initial": "a",
        "states": states,
        "transitions": [
            {"from": "a", "to": "b", "conditions": {"finished": True}},
            {"from": "b", "to": "a", "conditions": {"finished": True}},
        ],
    }
    f = tmp_path / "stuck.json"
    f.write_text(json.dumps(doc))
    assert main(["anim", "validate", str(f)]) == 1
    assert f"{f}: no state the graph reaches (a, b) is interruptible, so it never accepts a command" in (
        capsys.readouterr().err
    )
