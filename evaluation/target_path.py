"""The simulated target's motion for `chameleon mission --target-path FILE` (JSON).

Two forms, world metres and rig seconds (x forward of the robot's start, y left):

- waypoints with times, the target moving straight between them at constant speed and
  resting at the last one (and at the first until its time)::

      {"waypoints": [[0.0, 4.0, 0.5], [6.0, 5.0, 2.5], [8.0, 5.0, 2.5], [14.0, 3.0, 1.0]]}

  each entry [t_s, x_m, y_m], times strictly increasing;
- a speed profile from a start, segment by segment::

      {"start_xy_m": [4.0, 0.5], "heading_deg": 90,
       "segments": [{"duration_s": 4, "speed_m_s": 0.3, "turn_deg_s": 0},
                    {"duration_s": 2, "speed_m_s": 0.0},
                    {"duration_s": 6, "speed_m_s": 0.5, "turn_deg_s": 20}]}

  heading counter-clockwise from +x; each segment drives at its speed, turning at
  turn_deg_s (left +); after the last segment the target rests.

Speeds may not exceed MAX_SPEED_M_S. A bad file is refused with a message naming the file
and the key.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from evaluation.errors import InputError

MAX_SPEED_M_S = 0.5
_STEP_S = 0.01  # integration step of a speed profile (s)


def _bad(path, key: str, why: str) -> InputError:
    return InputError(f"--target-path {path}: {key} {why}")


def _num(path, key: str, v, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _bad(path, key, f"must be a finite number, got {v!r}")
    if lo is not None and v < lo or hi is not None and v > hi:
        raise _bad(path, key, f"must lie in {lo:g}..{hi:g}, got {v!r}")
    return float(v)


def load_target_path(path: str | Path) -> Callable[[float], tuple[float, float]]:
    """xy(t_s) -> (x, y) world metres from a target path file."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"--target-path {p} does not exist; give a JSON file (see --help)")
    try:
        doc = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"--target-path {p}: not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or ("waypoints" in doc) == ("segments" in doc):
        raise InputError(
            f"--target-path {p}: needs exactly one of the keys 'waypoints' or 'segments'"
        )
    extra = set(doc) - {"waypoints", "segments", "start_xy_m", "heading_deg"}
    if extra:
        raise _bad(p, ", ".join(sorted(extra)), "is not a key of a target path")
    if "waypoints" in doc:
        return _waypoints(p, doc["waypoints"])
    return _profile(p, doc)


def _waypoints(p, wps) -> Callable[[float], tuple[float, float]]:
    if not isinstance(wps, list) or len(wps) < 1:
        raise _bad(p, "waypoints", "must be a list of [t_s, x_m, y_m]")
    rows = []
    for i, w in enumerate(wps):
        if not isinstance(w, list) or len(w) != 3:
            raise _bad(p, f"waypoints[{i}]", f"must be [t_s, x_m, y_m], got {w!r}")
        rows.append([_num(p, f"waypoints[{i}][{k}]", v) for k, v in enumerate(w)])
    a = np.array(rows)
    for i in range(1, len(a)):
        dt = a[i, 0] - a[i - 1, 0]
        if dt <= 0:
            raise _bad(p, f"waypoints[{i}][0]", "times must increase strictly")
        v = math.hypot(*(a[i, 1:] - a[i - 1, 1:])) / dt
        if v > MAX_SPEED_M_S + 1e-9:
            raise _bad(p, f"waypoints[{i}]", f"needs {v:.2f} m/s; at most {MAX_SPEED_M_S:g} m/s")
    t, x, y = a[:, 0], a[:, 1], a[:, 2]
    return lambda ts: (float(np.interp(ts, t, x)), float(np.interp(ts, t, y)))


def _profile(p, doc) -> Callable[[float], tuple[float, float]]:
    start = doc.get("start_xy_m")
    if not isinstance(start, list) or len(start) != 2:
        raise _bad(p, "start_xy_m", "must be [x_m, y_m]")
    x0, y0 = (_num(p, f"start_xy_m[{k}]", v) for k, v in enumerate(start))
    h = math.radians(_num(p, "heading_deg", doc.get("heading_deg", 0.0)))
    segs = doc["segments"]
    if not isinstance(segs, list) or not segs:
        raise _bad(p, "segments", "must be a non-empty list of tables")
    ts, xs, ys = [0.0], [x0], [y0]
    t, x, y = 0.0, x0, y0
    for i, s in enumerate(segs):
        if not isinstance(s, dict):
            raise _bad(p, f"segments[{i}]", "must be a table")
        bad = set(s) - {"duration_s", "speed_m_s", "turn_deg_s"}
        if bad:
            raise _bad(p, f"segments[{i}].{sorted(bad)[0]}", "is not a segment key")
        d = _num(p, f"segments[{i}].duration_s", s.get("duration_s"), 0.0, 3600.0)
        v = _num(p, f"segments[{i}].speed_m_s", s.get("speed_m_s", 0.0), 0.0, MAX_SPEED_M_S)
        w = math.radians(_num(p, f"segments[{i}].turn_deg_s", s.get("turn_deg_s", 0.0)))
        n = max(1, math.ceil(d / _STEP_S))
        dt = d / n
        for _ in range(n):
            x += v * dt * math.cos(h + 0.5 * w * dt)
            y += v * dt * math.sin(h + 0.5 * w * dt)
            h += w * dt
            t += dt
            ts.append(t)
            xs.append(x)
            ys.append(y)
    T, X, Y = np.array(ts), np.array(xs), np.array(ys)
    return lambda tq: (float(np.interp(tq, T, X)), float(np.interp(tq, T, Y)))
