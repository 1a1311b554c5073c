"""`chameleon validate` throughput: samples a second with one process and with --workers 2.

    python benchmarks/bench_validate.py [--samples N] [--resolution WxH] [--model FILE]

Makes one set of `dataset`'s default randomisation (realistic rig, seed 5), then runs
`chameleon validate` on it as fresh processes, one worker then two (the project's stack,
with --model where given), and checks that both wrote the same validation.json. Prints
one JSON document:

    {"validate": {"samples": ., "one_worker_s": ., "two_workers_s": .,
                  "samples_per_s": {"one_worker": ., "two_workers": .},
                  "speedup_2_vs_1": ., "same_file": true, "load_average_1min": [.,.]}}

Wall times include each run's start-up (imports, spawning the workers, loading the stack),
so a small set understates the speed-up; on a shared machine they swing with its load,
which is given before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CODE = "import sys; from cli.main import main; sys.exit(main(sys.argv[1:]))"


def _chameleon(*args: str) -> float:
    """Wall seconds of one `chameleon` command in a fresh process (bench_dataset's timer)."""
    from bench_dataset import _run_timed

    wall, _ = _run_timed(
        [sys.executable, "-c", CODE, *args], {**os.environ, "PYTHONPATH": str(ROOT)}
    )
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=200, help="samples in the set")
    ap.add_argument("--resolution", default="640x480")
    ap.add_argument("--model", default=None, help="a target model for the project's stack")
    ap.add_argument("--quick", action="store_true", help="seconds: 4 samples at 320x240")
    a = ap.parse_args()
    if a.quick:
        a.samples, a.resolution = 4, "320x240"
    tmp = Path(tempfile.mkdtemp(prefix="bench-validate-"))
    try:
        s = tmp / "set"
        _chameleon("dataset", "--count", str(a.samples), "--seed", "5", "--workers", "2",
                   "--resolution", a.resolution, "--out", str(s))  # fmt: skip
        model = ["--model", a.model] if a.model else []
        load0 = os.getloadavg()[0]
        walls, docs = {}, {}
        for k in (1, 2):
            out = ["--out", str(s / f"validation-{k}.json")]  # each run its own file
            walls[k] = _chameleon("validate", str(s), "--workers", str(k), *model, *out)
            docs[k] = Path(out[1]).read_bytes()
        print(
            json.dumps(
                {
                    "validate": {
                        "samples": a.samples,
                        "resolution": a.resolution,
                        "model": a.model,
                        "one_worker_s": walls[1],
                        "two_workers_s": walls[2],
                        "samples_per_s": {
                            "one_worker": a.samples / walls[1],
                            "two_workers": a.samples / walls[2],
                        },
                        "speedup_2_vs_1": walls[1] / walls[2],
                        "same_file": docs[1] == docs[2],
                        "load_average_1min": [load0, os.getloadavg()[0]],
                    }
                },
                indent=1,
            )
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
