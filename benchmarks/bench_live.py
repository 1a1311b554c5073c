"""The live view's cost: mission frames per wall second with and without `--live`
(hw.recording.live) with a Foxglove client subscribed to every topic (a separate process
that receives and discards the messages, as a viewer would). The issue's bound: the live
view may cost the mission at most 10 % of its speed. Flat scene, 320x240, pyrender, the
target moving at 0.15 m/s; runs alternate (off, on, off, on, ...) so that a change of the
machine's load hits both. Besides the two speeds and the process CPU a frame (whose gaps a
loaded machine blurs by several per cent either way) it prints the live view's own CPU a
frame, measured where it is spent (thread CPU time in the live code on the mission's thread,
the publisher thread's, the SDK server threads'), over the mission's CPU a frame without it:
the steadiest figure on a shared machine. Prints JSON.

Run: .venv/bin/python benchmarks/bench_live.py [--quick] [--repeats N] [--frames N]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import statistics
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from control.mission import Mission, MissionConfig  # noqa: E402
from hw.recording.live import DEFAULT_MAX_FRAME_HZ, attach_live  # noqa: E402
from perception.pipeline import Perception  # noqa: E402
from synth.scene import target_rest_position  # noqa: E402
from synth.sim_rig import SimRig  # noqa: E402


def client_main(url: str) -> None:
    """Subscribe to every advertised channel and count what arrives until stdin closes."""
    import websockets

    async def run():
        got = {"messages": 0, "bytes": 0}
        async with websockets.connect(
            url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], max_size=None
        ) as ws:
            channels = []
            while not channels:
                msg = json.loads(await ws.recv())
                if msg["op"] == "advertise":
                    channels = [c["id"] for c in msg["channels"]]
            subs = [{"id": i, "channelId": c} for i, c in enumerate(channels)]
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            print("subscribed", flush=True)
            loop = asyncio.get_running_loop()
            done = loop.run_in_executor(None, sys.stdin.read)
            quiet = 0  # after stdin closes: until 0.5 s pass with nothing more
            while not done.done() or quiet < 5:
                try:
                    data = await asyncio.wait_for(ws.recv(), 0.1)
                    quiet = 0
                except TimeoutError:
                    quiet += done.done()
                    continue
                except websockets.ConnectionClosed:
                    break
                if isinstance(data, bytes):
                    got["messages"] += 1
                    got["bytes"] += len(data)
        print(json.dumps(got), flush=True)

    asyncio.run(run())


def _timed(fn, spent: list[float], depth: list[int]):
    """`fn` adding its thread CPU time to spent[0] when no other timed call encloses it
    (CPU, not wall: another process taking the core does not count)."""

    def timed(*a, **k):
        depth[0] += 1
        t0 = time.thread_time()
        try:
            return fn(*a, **k)
        finally:
            depth[0] -= 1
            if depth[0] == 0:
                spent[0] += time.thread_time() - t0

    return timed


def _server_threads_cpu_s() -> float:
    """CPU seconds of the SDK's server threads (tokio workers) so far (Linux /proc)."""
    total, tick = 0, os.sysconf("SC_CLK_TCK")
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as fh:
                stat = fh.read()
        except OSError:
            continue
        comm = stat[stat.index("(") + 1 : stat.rindex(")")]
        if comm.startswith("tokio"):
            fields = stat[stat.rindex(")") + 2 :].split()
            total += int(fields[11]) + int(fields[12])  # utime, stime
    return total / tick


def one_run(frames: int, live: bool, background: bool = False, every: bool = False) -> dict:
    rig = SimRig(scene="flat", resolution="320x240", seed=0)
    p0 = np.asarray(rig.scene.target.position_world_m[:2], float)
    v = np.array([0.0, 0.15])
    rig.set_target_trajectory(lambda t: target_rest_position(rig.scene, *(p0 + v * t)))
    view, server, client = rig.rig_view(), None, None
    if live:
        view, server = attach_live(
            view, 0, max_frame_hz=None if every else DEFAULT_MAX_FRAME_HZ, background=background
        )
        client = subprocess.Popen(
            [sys.executable, __file__, "--client", server.url],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert client.stdout.readline().strip() == "subscribed"
        end = time.monotonic() + 10
        while not server.has_subscribers("/left/image/compressed"):
            assert time.monotonic() < end, "the client never subscribed"
            time.sleep(0.01)
    mission = Mission(view, MissionConfig(track_frames=frames), Perception(spec=rig.spec))
    spent, depth = [0.0], [0]
    if live:
        view.follow(mission.log)
        # what the live view costs the mission's thread: queueing the publications (the
        # publisher thread does the rest; its CPU time is server.cpu_s)
        for name in ("submit",):
            setattr(view.server, name, _timed(getattr(view.server, name), spent, depth))
        for name in ("_publish_state", "flush"):
            setattr(view, name, _timed(getattr(view, name), spent, depth))
    c0, t0, k0 = os.times(), time.perf_counter(), _server_threads_cpu_s()
    log = mission.run()
    wall, c1, k1 = time.perf_counter() - t0, os.times(), _server_threads_cpu_s()
    cpu = (c1.user - c0.user) + (c1.system - c0.system)
    out = {"live": live, "success": log.success, "wall_s": round(wall, 3)}
    images = sum(rig.frames_returned().values())
    if live:
        client.stdin.close()
        got = json.loads(client.stdout.readline())
        client.wait(timeout=30)
        view.close()
        n = max(1, sum(rig.frames_returned().values()))
        out["mission_thread_s"] = round(spent[0], 4)
        out["publisher_cpu_s"] = round(server.cpu_s, 4)
        out["server_threads_cpu_s"] = round(k1 - k0, 4)
        out["ms_per_frame"] = {
            "mission_thread": round(1e3 * spent[0] / n, 3),
            "publisher_cpu": round(1e3 * server.cpu_s / n, 3),
            "server_threads_cpu": round(1e3 * (k1 - k0) / n, 3),
        }
        out["dropped"] = server.dropped
        out["sent"] = sum(server.counts.values())
        out["client_received"] = got["messages"]
        out["client_mb"] = round(got["bytes"] / 1e6, 2)
    else:
        rig.close()
    out["frames"] = images
    out["frames_per_s"] = round(images / wall, 2)
    out["cpu_ms_per_frame"] = round(1e3 * cpu / images, 2)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 runs each, 20 tracked frames")
    ap.add_argument("--repeats", type=int, default=3, help="runs with and without --live")
    ap.add_argument("--frames", type=int, default=30, help="tracked frames per mission")
    ap.add_argument(
        "--background", action="store_true", help="publish on the server's publisher thread"
    )
    ap.add_argument("--every-frame", action="store_true", help="show every frame (no max_frame_hz)")
    ap.add_argument("--client", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.client:
        client_main(args.client)
        return
    repeats, frames = (3, 20) if args.quick else (args.repeats, args.frames)
    one_run(frames, False)  # warm-up, not counted: the first run pays the imports and caches
    runs = []
    for _ in range(repeats):
        for live in (False, True):
            runs.append(one_run(frames, live, args.background, args.every_frame))
    cpu_off = statistics.median(r["cpu_ms_per_frame"] for r in runs if not r["live"])
    cpu_on = statistics.median(r["cpu_ms_per_frame"] for r in runs if r["live"])
    off = statistics.median(r["frames_per_s"] for r in runs if not r["live"])
    on = statistics.median(r["frames_per_s"] for r in runs if r["live"])
    # the live view's CPU per frame (in the mission thread, the publisher thread and the
    # server's threads) over the mission's CPU per frame without it
    frame_cpu_s = statistics.median(r["cpu_ms_per_frame"] for r in runs if not r["live"]) / 1e3
    work = statistics.median(
        (r["mission_thread_s"] + r["publisher_cpu_s"] + r["server_threads_cpu_s"]) / r["frames"]
        for r in runs
        if r["live"]
    )
    print(
        json.dumps(
            {
                "benchmark": "live view cost (mission frames/s, flat 320x240)",
                "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
                "tracked_frames": frames,
                "publisher": "background thread" if args.background else "mission thread",
                "frames_shown": "every one"
                if args.every_frame
                else f"<= {DEFAULT_MAX_FRAME_HZ:g}/s a camera",
                "frames_per_s": {"without_live": off, "with_live": on},
                "cost_percent": round(100 * (off - on) / off, 1),
                "cpu_ms_per_frame": {"without_live": cpu_off, "with_live": cpu_on},
                "cpu_cost_percent": round(100 * (cpu_on - cpu_off) / cpu_off, 1),
                "live_cpu_ms_per_frame": round(1e3 * work, 3),
                "live_cpu_percent_of_mission_cpu": round(100 * work / frame_cpu_s, 1),
                "bound_percent": 10,
                "runs": runs,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
