"""The text summary `chameleon mission` prints, from the mission document alone (so it
reads the same on every rig): the phase table (mission time, s from its start), ONE
verdict line, what the mission found, and the evaluation against the truth where there
is one."""

from __future__ import annotations

import json
from typing import Any

#: (key, label, unit, decimals) of the tracking figures printed (rms / max)
_TRACK_LINES = (
    ("filter_px", "particle filter", "px", 2),
    ("refined_px", "refined centre", "px", 2),
    ("gaze_deg", "gaze direction", "deg", 3),
    ("world_m", "world position", "m", 4),
    ("centring_px", "off image centre", "px", 2),
)


def verdict(doc: dict[str, Any]) -> str:
    """The one verdict line: outcome (message; degraded reasons)."""
    bits = [doc["message"], *doc.get("degraded_reasons", [])]
    why = "; ".join(b for b in bits if b)
    return f"outcome: {doc['outcome']}" + (f" ({why})" if why else "")


def summary_lines(doc: dict[str, Any], files: tuple[str, ...] = ()) -> list[str]:
    m, ev = doc["mission"], doc["evaluation"]
    paper = doc["paper_timeline_s"]
    lines = ["phase    start_s   end_s  note"]
    for ph in m["phases"]:
        lines.append(f"{ph['phase']:<7} {ph['start_s']:8.2f} {ph['end_s']:7.2f}  {ph['note']}")
    lines.append(
        f"paper (Sec. 6): search ends ~{paper['search_end']:g} s, alignment "
        f"~{paper['align_end']:g} s, long focus ~{paper['zoom_end']:g} s"
    )
    lines.append(verdict(doc))
    if ev.get("why"):
        lines.append(f"  why (from truth): {ev['why']}")
    if doc["error"] is not None:
        lines.append(f"safe stop: {doc['message']}")
    det = m["detection"]
    if det is not None:
        b = det["bearing_deg"]
        lines.append(
            f"detection: {det['camera']} eye at ({det['center_px'][0]:.1f}, "
            f"{det['center_px'][1]:.1f}) px, azimuth {b['azimuth']:+.2f} deg, "
            f"elevation {b['elevation']:+.2f} deg, range {det['range_m']:.2f} m "
            f"({det['range_source']})"
        )
    e = (ev.get("detection") or {}).get("bearing_error_deg")
    if e is not None:
        lines.append(
            f"  bearing error vs truth: {e['angle']:.3f} deg (azimuth {e['azimuth']:+.3f}, "
            f"elevation {e['elevation']:+.3f} deg)"
        )
    al = m["alignment"]
    if al is not None:
        check = (
            "no stereo check"
            if al["stereo_range_m"] is None
            else f"stereo range {al['stereo_range_m']:.3f} m"
        )
        lines.append(
            f"alignment: body turned {al['gamma_deg']:+.2f} deg in {al['turn_s']:.2f} s; {check}"
        )
    ea = ev.get("alignment") or {}
    if ea.get("body_error_deg") is not None:
        lines.append(
            f"  body heading error vs truth: {ea['body_error_deg']:+.3f} deg "
            f"({ea['camera']} eye's check frame)"
        )
    if m["zoom"]:
        steps = " -> ".join(f"{z['focal_mm']:.1f}" for z in m["zoom"])
        lines.append(f"zoom: {steps} mm")
    t = ev.get("tracking")
    if t is not None:
        lines.append(
            f"tracking: {t['frames']} frames (realism {doc['rig']['realism']}, "
            f"{t['frames_without_truth']} without truth); rms / max vs truth:"
        )
        for key, label, unit, nd in _TRACK_LINES:
            s = t.get(key)
            if s and s["n"]:
                lines.append(f"  {label:<17} {s['rms']:.{nd}f} / {s['max']:.{nd}f} {unit}")
    elif m["track"]:
        lines.append(f"tracking: {len(m['track'])} frames")
    if ev["truth"] is None:
        lines.append(f"evaluation: {ev['message']}")
    elif ev.get("frames_without_truth"):
        lines.append(f"  {ev['frames_without_truth']} captured frames have no truth")
    b = doc["benchmark"]
    lines.append(
        json.dumps(
            {
                "benchmark": {
                    "rig_s": round(b["rig_s"], 3),
                    "wall_s": round(b["wall_s"], 3),
                    "rig_per_wall": round(b["rig_per_wall"], 3),
                }
            },
            allow_nan=False,
        )
    )
    if files:
        lines.append("wrote " + ", ".join(files))
    return lines
