"""``lat_sim COMMAND`` (lat_sim.cli.main): dispatch by name, importing only the
command that runs (``replay`` needs rclpy; nothing else may pull it in)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from lat_sim.cli import main as lat_sim_main
from lat_sim.closed_loop.section import save_section
from lat_sim.data.synthetic import random_sections

SRC = Path(__file__).resolve().parents[3]
DCFP = "14.9,3.38e4,1.61e6,2.34e5,8.46e3"


def test_dispatches_to_the_named_command(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (section,) = random_sections(91, 1, duration_s=(6.0, 6.0))
    path = save_section(section, tmp_path / "one.npz")
    args = ["evaluate", "--prepared", str(path), "--cfp", DCFP + ",1", "--dcfp", DCFP, "--json"]
    assert lat_sim_main.main(args) == 0
    assert [s["name"] for s in json.loads(capsys.readouterr().out)["sections"]] == ["one"]


@pytest.mark.parametrize("args", [[], ["-h"], ["--help"]])
def test_help_lists_the_commands(args: list[str], capsys: pytest.CaptureFixture) -> None:
    assert lat_sim_main.main(args) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: lat_sim COMMAND [ARGS...]")
    assert "commands: " + ", ".join(lat_sim_main.COMMANDS) in out


def test_unknown_command_is_one_line_and_exit_2(capsys: pytest.CaptureFixture) -> None:
    assert lat_sim_main.main(["tune"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown command 'tune'; commands: evaluate," in err


def test_every_command_names_a_module_with_main() -> None:
    # Found without importing them (replay would import rclpy).
    for module in lat_sim_main.COMMANDS.values():
        spec = importlib.util.find_spec(module)
        assert spec is not None and spec.origin, module
        assert "\ndef main(" in Path(spec.origin).read_text(), module


def test_importing_the_dispatcher_imports_no_command() -> None:
    code = (
        "import sys, lat_sim.cli.main\n"
        "print(sorted(m for m in sys.modules if m.startswith(('lat_sim.cli.', 'rclpy'))))"
    )
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(SRC / "lat_sim"), str(SRC / "lat_planner")]),
    }
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "['lat_sim.cli.main']"
