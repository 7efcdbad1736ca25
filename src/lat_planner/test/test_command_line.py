"""The one-line errors every executable shares (lat_planner.command_line)."""

from __future__ import annotations

import pytest
from lat_planner.command_line import OneLineArgumentParser, fail, one_line, warn, write_error


def test_an_argument_error_is_one_line_with_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    parser = OneLineArgumentParser(prog="tool")
    parser.add_argument("--weights")
    with pytest.raises(SystemExit) as stop:
        parser.parse_args(["--weights", "-1,2"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tool: error: ")
    assert "--option=VALUE" in err and "(see --help)" in err


def test_fail_warn_and_write_error_fold_a_message_onto_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert one_line("a\n  b\tc ") == "a b c"
    write_error("p", "x\ny")
    warn("p", "careful\nnow")
    with pytest.raises(SystemExit) as stop:
        fail("p", "bad\n input", status=3)
    assert stop.value.code == 3
    assert capsys.readouterr().err.splitlines() == [
        "p: error: x y",
        "p: warning: careful now",
        "p: error: bad input",
    ]
