"""Every figure README.md and docs/ state quotes docs/results.json (`chameleon figures`)."""

from pathlib import Path

from cli.main import main

ROOT = Path(__file__).resolve().parents[2]


def test_the_docs_quote_only_the_results_file(capsys):
    code = main(["figures", "--check", "--root", str(ROOT)])
    assert code == 0, capsys.readouterr().err
