"""Blender Cycles backend speed (see synth/blender_bench.py). Prints JSON.

Run: .venv/bin/python benchmarks/bench_blender.py [--quick] [--frames N] [--batch N]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from synth.blender_bench import bench_blender  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=3, help="draft and bare frames per size")
    ap.add_argument("--val-frames", type=int, default=1, help="validation frames per size")
    ap.add_argument("--batch", type=int, default=50, help="frames of the one-session batch")
    ap.add_argument(
        "--scene", default=None, help="built-in scene or a .toml file (sand; --quick: flat)"
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="seconds: one 320x240 draft and bare frame of flat, no validation or batch",
    )
    args = ap.parse_args()
    args.scene = args.scene or ("flat" if args.quick else "sand")
    if args.quick:
        result = bench_blender(("320x240",), 1, 0, 0, args.scene)
    else:
        result = bench_blender(
            frames=args.frames, val_frames=args.val_frames, batch=args.batch, scene_name=args.scene
        )
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
