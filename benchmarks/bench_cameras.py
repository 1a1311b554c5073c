"""Frames per second through HTTP: the loopback MJPEG camera (synth.emulators.mjpeg) read by
the camera driver (hw.drivers.camera, OpenCV's FFmpeg backend), at 320x240 and 640x480.

For each size, two runs: the server asked for more frames than the pipeline can carry
(``max``: the throughput), and at a camera's 30 fps (does the driver keep up). Frames are
test cards with seeded noise (JPEG sizes like a real scene's), rendered before the run, so
the figures are JPEG encode + HTTP + decode + BGR->RGB. Latency: the driver's grab time
minus the server's tick time of the same frame (found by its card index). Prints JSON.

Run: .venv/bin/python benchmarks/bench_cameras.py [--seconds S]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from hw.drivers.camera import Camera, CameraConfig  # noqa: E402
from hw.errors import FrameTimeout  # noqa: E402
from synth.emulators.mjpeg import MjpegServer, card_image, card_index  # noqa: E402


def textured_cards(width: int, height: int, n: int = 64, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        img = card_image(i, width, height).astype(np.int16)
        band = max(height // 8, 4)
        noise = rng.normal(0, 12, (height - band, width, 3))
        img[band:] = np.clip(img[band:] + noise, 0, 255)
        out.append(img.astype(np.uint8))
    return out


def run(width: int, height: int, fps: float, seconds: float, quality: int) -> dict:
    imgs = textured_cards(width, height)
    n = len(imgs)
    with MjpegServer(lambda i, t: imgs[i % n], fps=fps, quality=quality) as srv:
        cfg = CameraConfig(source=srv.url, name="bench", exposure_s=0.0, stall_s=2.0)
        with Camera(cfg) as cam:
            cam.read(10.0)
            got, lat, dropped = 0, [], 0
            t0 = time.monotonic()
            first_seq = None
            while time.monotonic() - t0 < seconds:
                try:
                    f = cam.read(2.0)
                except FrameTimeout:
                    break
                first_seq = f.seq if first_seq is None else first_seq
                got += 1
                dropped += f.dropped
                ticks = dict(list(srv.frame_log)[-256:])
                tick = ticks.get(_served_index(f.image, srv, n))
                if tick is not None:
                    lat.append(f.stamp_s - tick)
            elapsed = time.monotonic() - t0
            grabbed = f.seq - first_seq + 1 if got else 0
            health = cam.health()
        rendered = srv.frames_rendered
    jpeg_kb = _jpeg_kb(imgs[0], quality)
    lat_ms = np.array(lat) * 1000.0
    return {
        "size": f"{width}x{height}",
        "server_fps_asked": fps,
        "jpeg_kb": round(jpeg_kb, 1),
        "server_fps_sent": round(rendered / elapsed, 1),
        "driver_fps_grabbed": round(grabbed / elapsed, 1),
        "reader_fps": round(got / elapsed, 1),
        "dropped_by_driver": dropped,
        "latency_ms_mean": round(float(lat_ms.mean()), 2) if lat else None,
        "latency_ms_p95": round(float(np.percentile(lat_ms, 95)), 2) if lat else None,
        "health_ok": health.ok,
    }


def _served_index(img: np.ndarray, srv: MjpegServer, n: int) -> int:
    """The server's frame index from the card (mod n frames) and the frame log."""
    k = card_index(img)
    for index, _ in reversed(list(srv.frame_log)[-256:]):
        if index % n == k % n:
            return index
    return -1


def _jpeg_kb(img: np.ndarray, quality: int) -> float:
    import cv2

    ok, buf = cv2.imencode(".jpg", img[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    return len(buf) / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=2.0, help="seconds per run")
    ap.add_argument("--quality", type=int, default=90, help="JPEG quality")
    ap.add_argument("--quick", action="store_true", help="seconds: 320x240, 0.3 s a run")
    args = ap.parse_args()
    if args.quick:
        args.seconds = 0.3
    runs = []
    for width, height in ((320, 240),) if args.quick else ((320, 240), (640, 480)):
        for fps in (1000.0, 30.0):
            runs.append(run(width, height, fps, args.seconds, args.quality))
    out = {
        "benchmark": "cameras_http_mjpeg",
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "seconds_per_run": args.seconds,
        "runs": runs,
    }
    print(json.dumps(out, indent=2, allow_nan=False))


if __name__ == "__main__":
    main()
