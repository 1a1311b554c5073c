"""`report.html`: one self-contained page per mission (and per search experiment) that a
person reads: figures as inline base64 PNGs drawn by matplotlib (Agg), no script, no
style sheet or font from anywhere, so it opens offline and fetches nothing.

Mission figures: the phase timeline; joint angles over time (the paper's Fig. 14); zoom
and tracking error over time (Fig. 17); the scans' footprints on the ROI (Fig. 11); key
frames from both eyes with the mission's detection (green circle) and the true centre
(magenta cross). The evaluation table's cells carry `data-key` (the dotted path in
mission.json) so a reader, or a test, can check them against the JSON.
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Iterable

import numpy as np

from hw.interface import Frame, RigWrapper, StereoPair
from hw.spec import SIDES

PHASE_COLOURS = {
    "SEARCH": "#4c72b0",
    "SHIFT": "#8172b2",
    "ALIGN": "#dd8452",
    "ZOOM": "#55a868",
    "TRACK": "#c44e52",
}


#: tracked looks whose frames the report may show: at most this many, evenly spaced
TRACK_SAMPLES = 16


def track_sample_indices(n: int, samples: int = TRACK_SAMPLES) -> range:
    """Indices of the tracked looks (of `n`) whose frames are kept: the multiples of the
    smallest power-of-two stride that leaves at most `samples` of them (a stride only
    doubles as `n` grows, so a look once dropped is never wanted again)."""
    stride = 1
    while -(-n // stride) > samples:
        stride *= 2
    return range(0, n, stride)


class FrameKeeper(RigWrapper):
    """Passes everything through and keeps, as JPEGs (quality 85) by (camera, seq), only
    the frames the report can show, so its memory is bounded whatever the mission's
    length: the frames of every detection, the last alignment's check frames, the frames
    of the tracked looks `track_sample_indices` names and of the last look. A frame waits
    as pending while the record that may name it is open (a scan under way, a look not
    yet logged): until the log (`follow(log)`, the mission's MissionLog, read as it
    grows) gains a record. Without a log it keeps nothing."""

    def __init__(self, rig, log=None, track_samples: int = TRACK_SAMPLES, quality: int = 85):
        super().__init__(rig)
        self.log = log
        self.track_samples = track_samples
        self.quality = quality
        self.jpeg: dict[tuple[str, int], tuple[float, bytes]] = {}
        self._pending: dict[tuple[str, int], tuple[int, ...]] = {}
        #: the most frames held at once
        self.peak = 0

    def follow(self, log) -> None:
        self.log = log

    def _version(self) -> tuple[int, ...]:
        log = self.log
        return tuple(len(x) for x in (log.transitions, log.searches, log.alignments, log.track)) + (
            len(log.detections),
        )

    def wanted(self) -> set[tuple[str, int]]:
        """(camera, seq) of the frames the report shows, as the log stands now."""
        log = self.log
        keys = {(d.camera, d.seq) for d in log.detections}
        if log.alignment is not None:
            keys |= set(log.alignment.check_seq.items())
        n = len(log.track)
        for i in track_sample_indices(n, self.track_samples):
            keys |= set(log.track[i].seq.items())
        if n:
            keys |= set(log.track[-1].seq.items())
        return keys

    def settle(self) -> None:
        """The mission is over: drop every frame the report does not show."""
        if self.log is not None:
            wanted = self.wanted()
            self.jpeg = {k: v for k, v in self.jpeg.items() if k in wanted}
        self._pending = {}

    def _keep(self, f: Frame) -> Frame:
        if self.log is None:
            return f
        import cv2

        version = self._version()
        self._pending = {k: v for k, v in self._pending.items() if v == version}
        wanted = self.wanted()
        self.jpeg = {k: v for k, v in self.jpeg.items() if k in wanted or k in self._pending}
        ok, buf = cv2.imencode(
            ".jpg", f.image[:, :, ::-1], [int(cv2.IMWRITE_JPEG_QUALITY), self.quality]
        )
        if ok:
            self.jpeg[f.key] = (f.stamp_s, buf.tobytes())
            self._pending[f.key] = version
        self.peak = max(self.peak, len(self.jpeg))
        return f

    def frame(self, camera: str, timeout_s: float = 1.0) -> Frame:
        return self._keep(self.inner.frame(camera, timeout_s))

    # captures go to the inner rig whole, so a Recorder inside records them as captures
    def capture(self, cameras=SIDES, timeout_s: float = 1.0) -> dict[str, Frame]:
        return {c: self._keep(f) for c, f in self.inner.capture(cameras, timeout_s).items()}

    def capture_pair(
        self, timeout_s: float = 1.0, max_skew_s: float = 0.02, max_grabs: int = 8
    ) -> StereoPair:
        pair = self.inner.capture_pair(timeout_s, max_skew_s, max_grabs)
        return StereoPair(self._keep(pair.left), self._keep(pair.right))


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(b64: str, alt: str, mime: str = "image/png") -> str:
    return f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{b64}">'


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _timeline(log) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 1.6))
    for p in log.phases:
        ax.barh(0, p.end_s - p.start_s, left=p.start_s, color=PHASE_COLOURS.get(p.phase, "k"))
        if p.end_s - p.start_s > 0.04 * max(log.phases[-1].end_s, 1e-9):
            ax.text(
                0.5 * (p.start_s + p.end_s),
                0,
                p.phase,
                ha="center",
                va="center",
                color="white",
                fontsize=8,
            )
    ax.set_yticks([])
    ax.set_xlabel("rig time (s)")
    ax.set_title("phase timeline")
    return _png(fig)


def _series(log, camera: str = "left"):
    rows = [r for r in log.telemetry if r.camera == camera] or log.telemetry
    t = np.array([r.stamp_s for r in rows])
    return rows, t


def _joints(log) -> str:
    plt = _plt()
    rows, t = _series(log)
    fig, ax = plt.subplots(figsize=(9, 3))
    for j, lab in (
        ("neck_pan_rad", "neck pan"),
        ("left_pan_rad", "left pan"),
        ("right_pan_rad", "right pan"),
        ("left_tilt_rad", "left tilt"),
        ("right_tilt_rad", "right tilt"),
    ):
        ax.plot(t, [math.degrees(r.joints.get(j, 0.0)) for r in rows], label=lab, lw=1)
    yaw = -np.degrees(np.unwrap([r.pose_xyyaw[2] for r in rows])) if rows else []
    ax.plot(t, yaw, label="body heading (right +)", lw=1.5, color="k")
    _shade(ax, log)
    ax.set_xlabel("rig time (s)")
    ax.set_ylabel("deg")
    ax.set_title("joint angles (cf. paper Fig. 14)")
    ax.legend(fontsize=7, ncol=3)
    return _png(fig)


def _shade(ax, log) -> None:
    for p in log.phases:
        ax.axvspan(p.start_s, p.end_s, color=PHASE_COLOURS.get(p.phase, "k"), alpha=0.06)


def _zoom_and_errors(log, per_frame_err: dict) -> str:
    plt = _plt()
    rows, t = _series(log)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 4.2), sharex=True)
    a1.plot(t, [r.joints.get("left_focal_mm", 0.0) for r in rows], label="left focal")
    rr, tr = _series(log, "right")
    a1.plot(tr, [r.joints.get("right_focal_mm", 0.0) for r in rr], "--", label="right focal")
    a1.set_ylabel("focal (mm)")
    a1.set_title("zoom and tracking error (cf. paper Fig. 17)")
    a1.legend(fontsize=7)
    for s in SIDES:
        pts = sorted(per_frame_err.get(s, []))
        if pts:
            a2.plot([p[0] for p in pts], [p[1] for p in pts], ".", ms=3, label=f"{s} error")
    a2.axhline(15.0, color="grey", lw=0.8, ls=":", label="paper's 15 px envelope")
    a2.set_ylabel("pixel error vs truth (px)")
    a2.set_xlabel("rig time (s)")
    a2.legend(fontsize=7)
    for a in (a1, a2):
        _shade(a, log)
    return _png(fig)


def _footprints(log) -> str:
    plt = _plt()
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(9, 3))
    ref = log.searches[0].heading_rad if log.searches else 0.0
    cols = {"left": "#4c72b0", "right": "#c44e52"}
    lo, hi = 0.0, 0.0
    for k, s in enumerate(log.searches[:4]):
        for cam, az, el, w, h in s.footprints:
            a = -math.degrees((az - ref + math.pi) % (2 * math.pi) - math.pi)  # right +
            x0 = a - math.degrees(w) / 2
            ax.add_patch(
                Rectangle(
                    (x0, math.degrees(el - h / 2)),
                    math.degrees(w),
                    math.degrees(h),
                    fill=False,
                    ec=cols.get(cam, "k"),
                    lw=1.0,
                    ls="-" if k % 2 == 0 else "--",
                )
            )
            lo, hi = min(lo, x0), max(hi, x0 + math.degrees(w))
    ax.set_xlim(min(lo, -180) - 5, max(hi, 180) + 5)
    ax.set_ylim(-45, 30)
    ax.set_xlabel("azimuth from the first scan's heading (deg, right +)")
    ax.set_ylabel("elevation (deg)")
    ax.set_title(
        "scan footprints (cf. paper Fig. 11): blue left eye, red right; dashed: the second scan"
    )
    return _png(fig)


def _key_frames(log, keeper, truths) -> list[tuple[str, str]]:
    """[(caption, base64 jpeg)] of the key frames with the mission's pixel (green circle)
    and the true centre (magenta cross) drawn; frames are named by (camera, seq)."""
    if keeper is None:
        return []
    import cv2

    wants: list[tuple[str, int | None, str]] = []
    if log.detection is not None:
        wants.append((log.detection.camera, log.detection.seq, "scan detection"))
    if log.alignment is not None:
        for s, seq in sorted(log.alignment.check_seq.items()):
            wants.append((s, seq, "after alignment"))
    n = len(log.track)
    if n:
        kept = track_sample_indices(n, keeper.track_samples)
        mid = min(kept, key=lambda i: abs(i - n // 2))
        for i, what in ((mid, f"tracked frame {mid + 1} of {n}"), (n - 1, "last tracked frame")):
            for s in SIDES:
                wants.append((s, log.track[i].seq.get(s), what))
    px = {(r.camera, r.seq): r.center_px for r in log.telemetry}
    out = []
    for cam, seq, what in wants:
        held = keeper.jpeg.get((cam, seq))
        if seq is None or held is None:
            continue
        stamp, data = held
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        uv = px.get((cam, seq))
        if uv is not None:
            cv2.circle(img, (int(round(uv[0])), int(round(uv[1]))), 9, (0, 220, 0), 1)
        t = truths.get(cam, seq=seq) if truths is not None else None
        if t is not None and t.target.visible and t.target.center_px is not None:
            u, v = (int(round(c)) for c in t.target.center_px)
            cv2.drawMarker(img, (u, v), (255, 0, 255), cv2.MARKER_CROSS, 8, 1)
        ok, buf = cv2.imencode(".jpg", img, [int(cv2.IMWRITE_JPEG_QUALITY), 85])
        if ok:
            out.append((f"{what}: {cam} eye, t = {stamp:.2f} s", base64.b64encode(buf).decode()))
    return out


def _get(doc: dict, dotted: str):
    v = doc
    for k in dotted.split("."):
        if isinstance(v, dict) and k in v:
            v = v[k]
        elif isinstance(v, list) and k.isdigit() and int(k) < len(v):
            v = v[int(k)]
        else:
            return None
    return v


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    return html.escape(str(v))


def table(doc: dict, keys: Iterable[tuple[str, str]]) -> str:
    """An HTML table of (label, dotted key) rows that exist in `doc`."""
    rows = []
    for label, key in keys:
        v = _get(doc, key)
        if v is None or isinstance(v, dict | list):
            continue
        rows.append(
            f'<tr><th>{html.escape(label)}</th><td data-key="{html.escape(key)}">'
            f"{_fmt(v)}</td></tr>"
        )
    return '<table class="eval">' + "".join(rows) + "</table>"


MISSION_TABLE = (
    ("outcome", "outcome"),
    ("message", "message"),
    ("success", "mission.success"),
    ("rig", "rig.kind"),
    ("realism", "rig.realism"),
    ("truth", "evaluation.truth"),
    ("frames without truth", "evaluation.frames_without_truth"),
    ("search mode", "config.search_mode"),
    ("scans until detection", "mission.search_totals.scans"),
    ("images until detection", "mission.search_totals.images"),
    ("body rotations until detection", "mission.search_totals.body_rotations"),
    ("time to detect (s)", "mission.search_totals.time_to_detect_s"),
    ("vantage shifts", "mission.search_totals.vantage_shifts"),
    ("detection bearing error (deg)", "evaluation.detection.bearing_error_deg.angle"),
    ("detection azimuth error (deg)", "evaluation.detection.bearing_error_deg.azimuth"),
    ("detection elevation error (deg)", "evaluation.detection.bearing_error_deg.elevation"),
    ("detection range error (m)", "evaluation.detection.range_error_m"),
    ("body heading error (deg)", "evaluation.alignment.body_error_deg"),
    ("tracked frames", "evaluation.tracking.frames"),
    ("tracked frames without truth", "evaluation.tracking.frames_without_truth"),
    ("filter px RMS", "evaluation.tracking.filter_px.rms"),
    ("filter px max", "evaluation.tracking.filter_px.max"),
    ("refined px RMS", "evaluation.tracking.refined_px.rms"),
    ("refined px max", "evaluation.tracking.refined_px.max"),
    ("gaze error RMS (deg)", "evaluation.tracking.gaze_deg.rms"),
    ("gaze error max (deg)", "evaluation.tracking.gaze_deg.max"),
    ("world error RMS (m)", "evaluation.tracking.world_m.rms"),
    ("world error max (m)", "evaluation.tracking.world_m.max"),
    ("target off image centre RMS (px)", "evaluation.tracking.centring_px.rms"),
    ("predicted frames", "evaluation.predicted_frames"),
    ("false scan detections", "evaluation.false_detections"),
    ("why (truth)", "evaluation.why"),
    ("no truth", "evaluation.message"),
    ("rig seconds", "benchmark.rig_s"),
    ("rig s per wall s", "benchmark.rig_per_wall"),
)

_STYLE = """
body{font-family:sans-serif;max-width:1000px;margin:1em auto;color:#222}
img{max-width:100%} table.eval{border-collapse:collapse} .eval th{text-align:left;
padding:2px 10px 2px 0;font-weight:normal;color:#555} .eval td{font-family:monospace}
.frames{display:flex;flex-wrap:wrap;gap:8px} .frames figure{margin:0;font-size:80%}
"""


def page(title: str, body: str) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>"
        f"<h1>{html.escape(title)}</h1>{body}</body></html>\n"
    )


def mission_report(doc: dict, log, truths, keeper: FrameKeeper | None = None) -> str:
    """The mission's report.html (a string)."""
    parts = [f"<p>{html.escape(_summary(doc, log))}</p>"]
    parts.append("<h2>Evaluation</h2>" + table(doc, MISSION_TABLE))
    if log.phases:
        parts.append("<h2>Phases</h2>" + _img(_timeline(log), "phase timeline"))
        tr = "".join(
            f"<li>{t.stamp_s:.2f} s: {html.escape(str(t.source))} &rarr; "
            f"{html.escape(str(t.target))}: {html.escape(t.reason)}</li>"
            for t in log.transitions
        )
        parts.append(f"<ul>{tr}</ul>")
    if log.telemetry:
        parts.append("<h2>Joints</h2>" + _img(_joints(log), "joint angles"))
        err: dict[str, list] = {}
        for r in log.telemetry:
            if r.phase != "TRACK" or r.center_px is None or truths is None:
                continue
            t = truths.get(r.camera, r.stamp_s, r.seq)
            if t is not None and t.target.visible and t.target.center_px is not None:
                e = float(np.hypot(*np.subtract(r.center_px, t.target.center_px)))
                err.setdefault(r.camera, []).append((r.stamp_s, e))
        parts.append("<h2>Zoom and tracking</h2>" + _img(_zoom_and_errors(log, err), "zoom"))
    if log.searches:
        parts.append("<h2>Search footprint</h2>" + _img(_footprints(log), "scan footprints"))
    kf = _key_frames(log, keeper, truths)
    if kf:
        figs = "".join(
            f"<figure>{_img(b, c, 'image/jpeg')}<figcaption>{html.escape(c)}</figcaption></figure>"
            for c, b in kf
        )
        parts.append(
            "<h2>Key frames</h2><p>green circle: the mission's estimate; magenta cross: "
            f'the true centre</p><div class="frames">{figs}</div>'
        )
    rig = doc.get("rig", {})
    what = (
        f"{rig.get('scene')} seed {rig.get('seed')}"
        if rig.get("kind") == "simulator"
        else str(rig.get("rig_config") or rig.get("recording"))
    )
    return page(f"chameleon mission: {what}", "".join(parts))


def _summary(doc: dict, log) -> str:
    bits = [f"outcome {doc.get('outcome', log.outcome)}", log.reason]
    bits += log.degraded_reasons
    return "; ".join(b for b in bits if b)


EXPERIMENT_KEYS = ("trials", "detected", "detection_rate")
EXPERIMENT_METRICS = (
    "time_to_detect_s",
    "images",
    "rotations",
    "body_rotations",
    "neck_rotations",
    "eye_rotations",
    "servo_travel_deg",
    "body_travel_deg",
    "bearing_error_deg",
)


def experiment_report(doc: dict, png: bytes) -> str:
    """The search experiment's report.html: the plot and a table per mode."""
    modes = list(doc["modes"])
    head = "".join(f"<th>{html.escape(m)}</th>" for m in modes)
    rows = []
    for k in EXPERIMENT_KEYS:
        cells = "".join(
            f'<td data-key="modes.{m}.{k}">{_fmt(doc["modes"][m][k])}</td>' for m in modes
        )
        rows.append(f"<tr><th>{k}</th>{cells}</tr>")
    for k in EXPERIMENT_METRICS:
        for part in ("mean", "std"):
            cells = "".join(
                f'<td data-key="modes.{m}.{k}.{part}">{_fmt(doc["modes"][m][k][part])}</td>'
                for m in modes
            )
            rows.append(f"<tr><th>{k} ({part})</th>{cells}</tr>")
    ratio = doc.get("negative_over_synchronous") or {}
    rr = "".join(
        f'<tr><th>{html.escape(k)}</th><td data-key="negative_over_synchronous.{k}">'
        f"{_fmt(v)}</td></tr>"
        for k, v in ratio.items()
    )
    body = (
        f"<p>{doc['trials_per_scene']} placements per scene on {', '.join(doc['scenes'])}, "
        f"seed {doc['seed']}; metrics over the trials that detected the target.</p>"
        + _img(base64.b64encode(png).decode(), "experiment plot")
        + f'<h2>Per mode</h2><table class="eval"><tr><th></th>{head}</tr>{"".join(rows)}'
        "</table>"
        + (f'<h2>Negative over synchronous</h2><table class="eval">{rr}</table>' if rr else "")
    )
    return page("chameleon experiment: search modes", body)
