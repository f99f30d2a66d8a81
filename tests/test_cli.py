"""The npc-sdk command line: help, version, anim validate and anim simulate."""

from __future__ import annotations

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
