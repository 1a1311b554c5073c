"""An unknown flag is named with the subcommand's usage, not the top level's."""

import pytest

from cli.main import main


@pytest.mark.parametrize("command", ["mission", "dataset", "render", "budget"])
def test_unknown_flag_shows_the_subcommands_usage(command, capsys, tmp_path):
    assert main([command, "--no-such-flag", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"usage: chameleon {command} "), err
    assert err.rstrip().endswith(
        f"chameleon {command}: error: unrecognized arguments: --no-such-flag"
    )
    assert not (tmp_path / "o").exists()
