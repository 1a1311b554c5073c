"""Example worlds the project makes itself (nothing is downloaded): small glTF assets
authored with trimesh and a scene file that places them.

    python -m synth.example_worlds scenes/examples     # writes the .glb files there

Assets are authored +Y up, as glTF 2.0 specifies (synth.assets converts them to the
project's z-up axes): a traffic cone (a cone on a square base), a wooden crate with a
plank texture, and a rock outcrop (three fused, seeded bumpy icospheres). The same seed
writes the same bytes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

#: asset file name -> what it is
ASSETS = {
    "cone.glb": "an orange traffic cone, 0.5 m high on a 0.36 m square base",
    "crate.glb": "a 0.5 m wooden crate with a plank texture",
    "outcrop.glb": "a rock outcrop about 1.4 m across and 0.6 m high",
}


def _y_up(mesh):
    """The mesh (authored z up) turned so +Y is up, as glTF stores it."""
    import trimesh

    mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    return mesh


def traffic_cone():
    import trimesh

    cone = trimesh.creation.cone(radius=0.15, height=0.47, sections=32)
    cone.apply_translation([0, 0, 0.03])
    base = trimesh.creation.box((0.36, 0.36, 0.03))
    base.apply_translation([0, 0, 0.015])
    cone.visual.vertex_colors = (240, 90, 20, 255)
    base.visual.vertex_colors = (30, 30, 30, 255)
    return _y_up(trimesh.util.concatenate([cone, base]))


def crate():
    import PIL.Image
    import trimesh

    box = trimesh.creation.box((0.5, 0.5, 0.5))
    box.apply_translation([0, 0, 0.25])
    # planks: light and dark bands, 8 px each, on a 64 x 64 image
    rows = (np.arange(64) // 8) % 2
    tex = np.where(rows[:, None, None] == 0, [150, 105, 60], [110, 75, 40]).astype(np.uint8)
    tex = np.broadcast_to(tex, (64, 64, 3)).copy()
    v = box.vertices
    uv = np.c_[(v[:, 0] + v[:, 1]) / 1.0 + 0.5, v[:, 2] / 0.5] % 1.0
    box.visual = trimesh.visual.TextureVisuals(uv=uv, image=PIL.Image.fromarray(tex))
    return _y_up(box)


def rock_outcrop(seed: int = 0):
    import trimesh

    rng = np.random.default_rng([seed, 21])
    parts = []
    for centre, radius in (((0.0, 0.0), 0.6), ((0.55, 0.2), 0.4), ((-0.4, 0.35), 0.35)):
        s = trimesh.creation.icosphere(subdivisions=3, radius=radius)
        # smooth lumps: a few low-frequency waves over the sphere's directions
        u = s.vertices / radius
        bump = 1.0 + sum(
            0.08 * np.sin(3.0 * u @ rng.normal(size=3) + rng.uniform(0, 2 * np.pi))
            for _ in range(4)
        )
        s.vertices *= bump[:, None]
        s.vertices[:, 2] *= 0.8
        s.apply_translation([centre[0], centre[1], 0.0])
        parts.append(s)
    rock = trimesh.util.concatenate(parts)
    rock.visual.vertex_colors = (105, 100, 95, 255)
    return _y_up(rock)


def write_examples(out: Path) -> list[Path]:
    """Write the example assets into `out` (made if needed); returns their paths."""
    import trimesh

    out.mkdir(parents=True, exist_ok=True)
    makers = {"cone.glb": traffic_cone, "crate.glb": crate, "outcrop.glb": rock_outcrop}
    paths = []
    for name, make in makers.items():
        p = out / name
        trimesh.Scene(make()).export(p)
        paths.append(p)
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", default="scenes/examples", help="folder to write into")
    args = ap.parse_args(argv)
    for p in write_examples(Path(args.out)):
        print(f"wrote {p} ({p.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
