"""`chameleon dataset --verify` on a set missing many samples says so in a few lines."""

import json

from cli.main import main


def test_verify_counts_missing_samples_in_one_line(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[scene]\nviews_per_variant = 1\n")
    out = tmp_path / "set"
    args = ["dataset", "--resolution", "320x240", "--seed", "5", "--realism", "ideal"]
    assert main([*args, "--config", str(cfg), "--count", "2", "--out", str(out)]) == 0
    man = json.loads((out / "manifest.json").read_text())
    man["count"] = 200  # as a set cut short after 2 of 200 samples has it
    (out / "manifest.json").write_text(json.dumps(man))
    capsys.readouterr()
    assert main(["dataset", "--verify", str(out)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert "  samples: 198 of 200 missing (000002, 000003, 000004, 000005, 000006, ...)" in err
    assert len(err) <= 22, err  # at most 20 problems and a count of the rest, then the total
    assert not any(line.strip().startswith("samples/000007") for line in err)
