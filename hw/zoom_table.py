"""A camera's calibrated zoom table: intrinsics and distortion per zoom step, in the rig config.

`chameleon calibrate` measures, for each zoom step, the camera's K and plumb_bob
distortion and writes them into the rig config as an array of tables under the camera:

    [[cameras.left.zoom_table]]
    focal_mm = 6.0              # the zoom joint's value (as the head reports it), mm
    width = 640                 # the image size the entry holds for, px
    height = 480
    fx = 937.1                  # px, OpenCV convention (pixel centres at integers)
    fy = 937.3
    cx = 319.6
    cy = 239.8
    dist = [-0.05, 0.0, 0.0, 0.0, 0.0]   # k1, k2, p1, p2, k3
    rms_px = 0.04               # informational: RMS reprojection error, views, what was held
    views = 12

`ZoomTable.intrinsics(focal_mm)` interpolates linearly in focal_mm between entries; outside
the table it takes the nearest entry with fx, fy scaled by the focal-length ratio (the
pinhole law). `write_zoom_table` replaces one camera's table in a TOML file and keeps
every other byte of it (comments included), atomically. Plain Python: `import hw` stays light.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hw.atomic_io import write_text_atomic
from hw.numbers import is_finite_number
from hw.optics import Intrinsics
from hw.spec import SIDES

#: keys an entry must have, and the informational ones it may have
REQUIRED_KEYS = ("focal_mm", "width", "height", "fx", "fy", "cx", "cy", "dist")
OPTIONAL_KEYS = ("rms_px", "views", "dist_fixed", "principal_fixed", "max_radius")
#: the comment line that precedes a table this module wrote
MARKER = "# zoom table written by chameleon calibrate"


class ZoomTableError(ValueError):
    """A zoom table is missing, malformed or cannot be written; the message names the file,
    the key and the fix."""


@dataclass(frozen=True)
class ZoomEntry:
    """One zoom step: focal_mm (the zoom joint's value), image size, K terms (px), dist."""

    focal_mm: float
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, float, float, float, float]
    rms_px: float | None = None
    views: int | None = None
    dist_fixed: bool | None = None
    principal_fixed: bool | None = None
    max_radius: float | None = None

    def to_toml_lines(self) -> list[str]:
        out = [
            f"focal_mm = {_num(self.focal_mm)}",
            f"width = {int(self.width)}",
            f"height = {int(self.height)}",
            f"fx = {_num(self.fx)}",
            f"fy = {_num(self.fy)}",
            f"cx = {_num(self.cx)}",
            f"cy = {_num(self.cy)}",
            "dist = [" + ", ".join(_num(v) for v in self.dist) + "]",
        ]
        for key in OPTIONAL_KEYS:
            v = getattr(self, key)
            if v is None:
                continue
            if isinstance(v, bool):
                out.append(f"{key} = {'true' if v else 'false'}")
            elif isinstance(v, int):
                out.append(f"{key} = {v}")
            else:
                out.append(f"{key} = {_num(v)}")
        return out


def _num(v: float) -> str:
    """A TOML float that reads back as exactly `v`; non-finite values are refused."""
    v = float(v)
    if not math.isfinite(v):
        raise ZoomTableError(f"refusing to write a non-finite value {v!r} into a zoom table")
    return repr(v)


class ZoomTable:
    """Entries sorted by focal_mm (distinct), all of one image size."""

    def __init__(self, entries: list[ZoomEntry]):
        if not entries:
            raise ZoomTableError("a zoom table needs at least one entry")
        self.entries = sorted(entries, key=lambda e: e.focal_mm)
        sizes = {(e.width, e.height) for e in self.entries}
        if len(sizes) != 1:
            raise ZoomTableError(f"zoom table entries mix image sizes {sorted(sizes)}")
        fs = [e.focal_mm for e in self.entries]
        if len(set(fs)) != len(fs):
            raise ZoomTableError(f"zoom table has two entries at one focal_mm: {fs}")
        self.width, self.height = sizes.pop()

    @classmethod
    def from_toml(cls, value: Any, where: str) -> ZoomTable:
        """From the parsed `zoom_table` array; `where` ("FILE [cameras.left.zoom_table]")
        goes into every error."""
        if not isinstance(value, list) or not value:
            raise ZoomTableError(
                f"{where}: must be a non-empty array of tables ([[...zoom_table]] blocks)"
            )
        entries = []
        for i, t in enumerate(value):
            at = f"{where}[{i}]"
            if not isinstance(t, dict):
                raise ZoomTableError(f"{at}: must be a table")
            missing = [k for k in REQUIRED_KEYS if k not in t]
            if missing:
                raise ZoomTableError(
                    f"{at}: missing {', '.join(missing)} (needs {', '.join(REQUIRED_KEYS)})"
                )
            unknown = sorted(set(t) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
            if unknown:
                raise ZoomTableError(
                    f"{at}: unknown key(s) {unknown}; known: "
                    + ", ".join(REQUIRED_KEYS + OPTIONAL_KEYS)
                )
            for k in ("width", "height"):
                if not isinstance(t[k], int) or isinstance(t[k], bool) or t[k] <= 0:
                    raise ZoomTableError(f"{at}.{k}: must be a positive integer (px), got {t[k]!r}")
            for k in ("focal_mm", "fx", "fy"):
                if not is_finite_number(t[k]) or t[k] <= 0:
                    raise ZoomTableError(f"{at}.{k}: must be a finite number > 0, got {t[k]!r}")
            for k, n in (("cx", t["width"]), ("cy", t["height"])):
                if not is_finite_number(t[k]) or not -0.5 <= t[k] <= n - 0.5:
                    raise ZoomTableError(
                        f"{at}.{k}: must be a pixel coordinate inside the {n}-px image "
                        f"(-0.5 .. {n - 0.5}), got {t[k]!r}"
                    )
            d = t["dist"]
            if not isinstance(d, list) or len(d) not in (4, 5) or not all(map(is_finite_number, d)):
                raise ZoomTableError(
                    f"{at}.dist: must be [k1, k2, p1, p2, k3] (4 or 5 finite numbers), got {d!r}"
                )
            for k in ("rms_px", "max_radius"):
                if k in t and (not is_finite_number(t[k]) or t[k] < 0):
                    raise ZoomTableError(f"{at}.{k}: must be a finite number >= 0, got {t[k]!r}")
            if "views" in t and (not isinstance(t["views"], int) or isinstance(t["views"], bool)):
                raise ZoomTableError(f"{at}.views: must be an integer, got {t['views']!r}")
            for k in ("dist_fixed", "principal_fixed"):
                if k in t and not isinstance(t[k], bool):
                    raise ZoomTableError(f"{at}.{k}: must be true or false, got {t[k]!r}")
            entries.append(
                ZoomEntry(
                    focal_mm=float(t["focal_mm"]),
                    width=t["width"],
                    height=t["height"],
                    fx=float(t["fx"]),
                    fy=float(t["fy"]),
                    cx=float(t["cx"]),
                    cy=float(t["cy"]),
                    dist=tuple(float(v) for v in (list(d) + [0.0])[:5]),  # type: ignore[arg-type]
                    rms_px=None if "rms_px" not in t else float(t["rms_px"]),
                    views=t.get("views"),
                    dist_fixed=t.get("dist_fixed"),
                    principal_fixed=t.get("principal_fixed"),
                    max_radius=None if "max_radius" not in t else float(t["max_radius"]),
                )
            )
        try:
            return cls(entries)
        except ZoomTableError as exc:
            raise ZoomTableError(f"{where}: {exc}") from None

    def intrinsics(self, focal_mm: float) -> Intrinsics:
        """The camera at zoom joint value `focal_mm` (mm): linear interpolation between
        entries; beyond the ends the nearest entry, fx and fy scaled by the focal ratio."""
        f = float(focal_mm)
        if not (math.isfinite(f) and f > 0):
            raise ValueError(f"focal_mm must be a finite number > 0, got {focal_mm!r}")
        es = self.entries
        if f <= es[0].focal_mm or f >= es[-1].focal_mm or len(es) == 1:
            e = es[0] if f <= es[0].focal_mm else es[-1]
            s = f / e.focal_mm
            fx, fy, cx, cy, dist = e.fx * s, e.fy * s, e.cx, e.cy, e.dist
        else:
            i = next(k for k in range(1, len(es)) if es[k].focal_mm >= f)
            a, b = es[i - 1], es[i]
            w = (f - a.focal_mm) / (b.focal_mm - a.focal_mm)

            def lerp(x: float, y: float) -> float:
                return (1 - w) * x + w * y

            fx, fy, cx, cy = lerp(a.fx, b.fx), lerp(a.fy, b.fy), lerp(a.cx, b.cx), lerp(a.cy, b.cy)
            dist = tuple(lerp(x, y) for x, y in zip(a.dist, b.dist, strict=True))
        return Intrinsics(
            width=self.width,
            height=self.height,
            fx=fx,
            fy=fy,
            cx=cx,
            cy=cy,
            focal_mm=f,
            pixel_m=f * 1e-3 / fx,  # the effective pixel pitch the calibration implies
            dist=tuple(float(v) for v in dist),  # type: ignore[arg-type]
        )


def _header(side: str) -> re.Pattern:
    return re.compile(rf"^\s*\[\[\s*cameras\s*\.\s*\"?{side}\"?\s*\.\s*zoom_table\s*\]\]")


_ANY_HEADER = re.compile(r"^\s*\[")


def read_zoom_table(path: str | Path, side: str) -> ZoomTable | None:
    """The zoom table of camera `side` in the TOML file `path`, or None when it has none."""
    path = Path(path)
    doc = _load(path)
    cam = doc.get("cameras", {}).get(side, {})
    if not isinstance(cam, dict) or "zoom_table" not in cam:
        return None
    return ZoomTable.from_toml(cam["zoom_table"], f"{path} [cameras.{side}.zoom_table]")


def _load(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ZoomTableError(f"{path}: no such file") from None
    except OSError as exc:
        raise ZoomTableError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ZoomTableError(f"{path}: not a text (UTF-8 TOML) file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ZoomTableError(f"{path}: not valid TOML ({exc}); fix the file first") from None


def _without_table(doc: dict, side: str) -> dict:
    """A copy of a parsed config without cameras.<side>.zoom_table (and without the
    tables that removing it leaves empty)."""
    out = dict(doc)
    cams = dict(out.get("cameras", {}))
    cam = dict(cams.get(side, {}))
    cam.pop("zoom_table", None)
    if cam:
        cams[side] = cam
    else:
        cams.pop(side, None)
    if cams:
        out["cameras"] = cams
    else:
        out.pop("cameras", None)
    return out


def replace_zoom_table_text(text: str, side: str, table: ZoomTable, comment: str = "") -> str:
    """`text` (a TOML document) with camera `side`'s zoom table replaced by `table`: the
    old `[[cameras.<side>.zoom_table]]` blocks (and the marker comment before them) are
    cut, the new ones appended at the end; nothing else changes."""
    if side not in SIDES:
        raise ZoomTableError(f"camera must be one of {', '.join(SIDES)}, got {side!r}")
    lines = text.splitlines()
    head = _header(side)
    keep: list[str] = []
    i = 0
    while i < len(lines):
        if head.match(lines[i]):
            # drop the marker comment block this module wrote just before the table
            while keep and keep[-1].startswith(MARKER):
                keep.pop()
            j = i + 1
            while j < len(lines) and not _ANY_HEADER.match(lines[j]):
                j += 1
            # comments and blank lines right before the next header belong to it (unless
            # that header is this table's next block)
            k = j
            if j == len(lines) or not head.match(lines[j]):
                while k > i + 1 and (
                    not lines[k - 1].strip() or lines[k - 1].lstrip().startswith("#")
                ):
                    k -= 1
            i = k
            continue
        keep.append(lines[i])
        i += 1
    while keep and not keep[-1].strip():
        keep.pop()
    block = [""] if keep else []
    block.append(f"{MARKER}{': ' + comment if comment else ''}")
    for e in table.entries:
        block.append(f"[[cameras.{side}.zoom_table]]")
        block.extend(e.to_toml_lines())
        block.append("")
    return "\n".join(keep + block)


def write_zoom_table(
    path: str | Path, side: str, table: ZoomTable, comment: str = "", dry_run: bool = False
) -> Path:
    """Replace camera `side`'s zoom table in the TOML file `path` (created when missing),
    atomically; every other table, key and comment stays as it was. The result is parsed
    back and checked before it replaces the file: a file whose zoom table is written in
    another form (an inline array) is refused, untouched. `dry_run`: check only (before a
    long calibration, so that its result can be written)."""
    path = Path(path)
    if path.exists():
        text = path.read_text() if path.is_file() else None
        if text is None:
            raise ZoomTableError(f"{path}: is not a file; give a TOML file")
        old = _load(path)
    else:
        if not path.parent.is_dir():
            raise ZoomTableError(f"{path}: its folder {path.parent} does not exist")
        text, old = "", {}
    new_text = replace_zoom_table_text(text, side, table, comment)
    try:
        new = tomllib.loads(new_text)
    except tomllib.TOMLDecodeError as exc:
        raise ZoomTableError(
            f"{path}: cannot add [[cameras.{side}.zoom_table]] to this file ({exc}); "
            f"write [cameras.{side}] as a [table] (not an inline table) and remove any "
            f"other zoom_table = ... there"
        ) from None
    if _without_table(new, side) != _without_table(old, side):
        raise ZoomTableError(
            f"{path}: cameras.{side}.zoom_table is written in a form this command does not "
            f"edit; delete it by hand and run again"
        )
    back = ZoomTable.from_toml(new["cameras"][side]["zoom_table"], f"{path}")
    if back.entries != table.entries:
        raise ZoomTableError(
            f"{path}: cameras.{side}.zoom_table did not read back as written; delete it by "
            "hand and run again"
        )
    if dry_run:
        return path
    return write_text_atomic(path, new_text if new_text.endswith("\n") else new_text + "\n")


def split_camera_table(table: dict, where: str) -> tuple[dict, ZoomTable | None]:
    """A `[cameras.<side>]` table without its `zoom_table` (what the camera driver's config
    takes), and that zoom table parsed (None when there is none). For the hardware rig's
    loader: `where` ("FILE [cameras.left.zoom_table]") goes into every error."""
    rest = {k: v for k, v in table.items() if k != "zoom_table"}
    if "zoom_table" not in table:
        return rest, None
    return rest, ZoomTable.from_toml(table["zoom_table"], where)
