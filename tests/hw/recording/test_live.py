"""The live view seen by a WebSocket client speaking Foxglove's protocol (``websockets``):
it connects to 127.0.0.1, reads the advertised channels, subscribes to every topic and
decodes the binary message-data frames with mcap-ros2-support's CDR decoder built from the
advertised ``ros2msg`` schemas (not the rosbags serialiser the server uses). The content is
checked against the SimRig's frames: images decode with OpenCV to the frame's size and
pixels, CameraInfo carries the frame's K, /tf composed with scipy's quaternions gives the
frame's T_world_robot @ T_robot_cam with rig_tf's frame ids, joint states equal the rig's
readings, and the mission log's phase, detections and target arrive as published."""

from __future__ import annotations

import asyncio
import json
import math
import os
import socket
import struct
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from scipy.spatial.transform import Rotation

from control.mission_log import (
    DetectionRecord,
    MissionLog,
    ScanDetection,
    TrackRecord,
    TransitionRecord,
)
from hw.recording import rig_tf
from hw.recording.live import LiveRig, LiveServer, attach_live
from hw.spec import SIDES
from hw.transforms import make_T

websockets = pytest.importorskip("websockets")

ROOT = Path(__file__).resolve().parents[3]
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
#: quality-80 JPEG of a 320x240 flat-scene render: 43.8-44.0 dB measured; a 4 dB margin
MIN_PSNR_DB = 40.0
#: seconds a test waits for the server (generous: a loaded 2-core machine)
PATIENCE_S = 20.0


class FoxgloveClient:
    """A minimal Foxglove WebSocket client: advertise -> subscribe -> message data."""

    def __init__(self, url: str):
        self.url = url
        self.channels: dict[int, dict] = {}
        self.by_sub: dict[int, dict] = {}
        self.messages: dict[str, list[tuple[int, object]]] = defaultdict(list)
        self._decoders: dict[int, object] = {}

    async def __aenter__(self) -> FoxgloveClient:
        self.ws = await websockets.connect(self.url, subprotocols=SUBPROTOCOLS, max_size=None)
        while not self.channels:
            msg = json.loads(await asyncio.wait_for(self.ws.recv(), PATIENCE_S))
            if msg["op"] == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["id"]] = ch
        return self

    async def __aexit__(self, *exc) -> None:
        await self.ws.close()

    def channels_by_topic(self) -> dict[str, dict]:
        return {ch["topic"]: ch for ch in self.channels.values()}

    async def subscribe_all(self) -> None:
        subs = []
        for sub_id, (cid, ch) in enumerate(sorted(self.channels.items())):
            self.by_sub[sub_id] = ch
            schema = Schema(
                id=cid,
                name=ch["schemaName"],
                encoding=ch["schemaEncoding"],
                data=ch["schema"].encode(),
            )
            self._decoders[sub_id] = DecoderFactory().decoder_for(ch["encoding"], schema)
            subs.append({"id": sub_id, "channelId": cid})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def receive(self, until, timeout_s: float = PATIENCE_S) -> None:
        try:
            await self._receive(until, timeout_s)
        except TimeoutError:
            got = {t: len(v) for t, v in self.messages.items()}
            raise AssertionError(f"timed out; received {got}") from None

    async def _receive(self, until, timeout_s: float) -> None:
        """Decode message-data frames until `until(self.messages)` holds."""
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout_s
        while not until(self.messages):
            data = await asyncio.wait_for(self.ws.recv(), max(0.01, end - loop.time()))
            if isinstance(data, bytes) and data[0] == 0x01:
                sub_id, log_time = struct.unpack_from("<IQ", data, 1)
                msg = self._decoders[sub_id](data[13:])
                self.messages[self.by_sub[sub_id]["topic"]].append((log_time, msg))


def ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def to_T(tf) -> np.ndarray:
    q, t = tf.transform.rotation, tf.transform.translation
    return make_T(Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix(), np.array([t.x, t.y, t.z]))


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(float) - b.astype(float)) ** 2)
    return 10 * math.log10(255.0**2 / max(mse, 1e-12))


async def _wait_subscribed(server: LiveServer, topics) -> None:
    loop = asyncio.get_running_loop()
    end = loop.time() + PATIENCE_S
    while not all(server.has_subscribers(t) for t in topics):
        assert loop.time() < end, "the server never saw the client's subscriptions"
        await asyncio.sleep(0.02)


@pytest.fixture(scope="module")
def session():
    """A SimRig behind LiveRig, a client subscribed to everything, 3 captures of both
    cameras with moves and waits between, and a mission log that gains records."""
    from synth.sim_rig import SimRig

    sim = SimRig("flat", "320x240", seed=0)
    server = LiveServer(0, spec=sim.spec).start()
    rig = LiveRig(sim.rig_view(), server, max_frame_hz=None, state_rate_hz=1e6)
    log = MissionLog()
    rig.follow(log)
    frames = []
    published = {}

    async def run():
        async with FoxgloveClient(server.url) as client:
            published["advertised"] = {ch["topic"]: ch for ch in client.channels.values()}
            await client.subscribe_all()
            await _wait_subscribed(server, published["advertised"])
            for k in range(3):
                log.transitions.append(
                    TransitionRecord(rig.now_s(), None if k == 0 else "SEARCH", "ALIGN", "x")
                )
                caps = rig.capture()
                frames.append(caps)
                f = caps["left"]
                log.scan_detections.append(
                    ScanDetection("left", f.stamp_s, (100.0 + k, 50.0), 0.1, 0.0, 0.9, k == 2)
                )
                log.detections.append(
                    DetectionRecord(
                        "left",
                        f.stamp_s,
                        (100.0, 50.0),
                        0.1,
                        0.0,
                        0.9,
                        5.0,
                        "default",
                        (5.0, -0.5, 0.2 * k),
                    )
                )
                log.track.append(
                    TrackRecord(
                        stamp_s=f.stamp_s,
                        center_px={"left": (160.0, 120.0 + k), "right": (150.0, 121.0)},
                        rho={},
                        lost={},
                        position_world_m=(4.0, 1.0 + k, 0.1),
                        range_m=4.1,
                        drive=(0.0, 0.0),
                        seq={c: caps[c].seq for c in SIDES},
                    )
                )
                rig.command(
                    {
                        "left_pan_rad": 0.05 * (k + 1),
                        "neck_pan_rad": -0.03 * (k + 1),
                        "left_focal_mm": 6.0 + 3.0 * (k + 1),
                    }
                )
                rig.wait(0.2)
            log.transitions.append(TransitionRecord(rig.now_s(), "TRACK", None, "done"))
            rig.flush()
            published["history"] = rig.readings()
            await client.receive(
                lambda m: (
                    all(len(m[f"/{c}/image/compressed"]) >= 3 for c in SIDES)
                    and len(m["/mission/phase"]) >= 4
                    and len(m["/mission/target"]) >= 6
                    and len(m["/left/detections"]) >= 6
                    and len(m["/tf_static"]) >= 1
                )
            )
            return client.messages

    try:
        messages = asyncio.run(run())
    finally:
        rig.close_live()
    published["sim_still_open"] = sim.rig_view().capture()["left"].image.shape
    sim.close()
    return {"frames": frames, "messages": messages, "server": server, **published}


def test_every_topic_is_advertised_as_ros2_cdr(session):
    adv = session["advertised"]
    expected = {
        "/left/image/compressed": "sensor_msgs/msg/CompressedImage",
        "/right/camera_info": "sensor_msgs/msg/CameraInfo",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/pose_estimate": "geometry_msgs/msg/PoseStamped",
        "/left/detections": "visualization_msgs/msg/ImageMarker",
        "/mission/target": "visualization_msgs/msg/Marker",
        "/mission/phase": "std_msgs/msg/String",
    }
    for topic, msgtype in expected.items():
        assert adv[topic]["schemaName"] == msgtype
        assert adv[topic]["encoding"] == "cdr" and adv[topic]["schemaEncoding"] == "ros2msg"


def test_images_and_camera_info_match_the_frames(session):
    msgs = session["messages"]
    for cam in SIDES:
        imgs = {ns(m.header): m for _, m in msgs[f"/{cam}/image/compressed"]}
        infos = sorted((ns(m.header), m) for _, m in msgs[f"/{cam}/camera_info"])
        assert infos, f"no camera info of {cam}"
        for caps in session["frames"]:
            f = caps[cam]
            stamp = round(f.stamp_s * 1e9)
            img = imgs[stamp]
            assert img.format == "jpeg" and img.header.frame_id == f"{cam}_camera_optical"
            decoded = cv2.imdecode(np.frombuffer(bytes(img.data), np.uint8), cv2.IMREAD_COLOR)
            assert decoded.shape == f.image.shape == (240, 320, 3)
            assert psnr(decoded[:, :, ::-1], f.image) > MIN_PSNR_DB
            # the camera info a viewer holds for this image: the newest at or before it
            held = [m for t, m in infos if t <= stamp]
            assert held, f"{cam}: an image came before any camera info"
            info = held[-1]
            assert info.header.frame_id == f"{cam}_camera_optical"
            assert (info.width, info.height) == (320, 240)
            np.testing.assert_allclose(np.reshape(info.k, (3, 3)), f.intrinsics.K, atol=1e-9)
        # every camera info shares the header of an image, and log time is header stamp
        assert all(t in imgs for t, _ in infos)
        assert all(t == ns(m.header) for t, m in msgs[f"/{cam}/image/compressed"])
    # the left camera zoomed between frames: each change sent its camera info
    fx = {caps["left"].intrinsics.fx for caps in session["frames"]}
    assert len(fx) == 3 and len(msgs["/left/camera_info"]) >= 3


def test_tf_chains_give_each_frames_camera_pose(session):
    msgs = session["messages"]
    static = {tf.child_frame_id: tf for _, m in msgs["/tf_static"] for tf in m.transforms}
    by_stamp = defaultdict(dict)
    for _, m in msgs["/tf"]:
        for tf in m.transforms:
            by_stamp[ns(tf.header)][(tf.header.frame_id, tf.child_frame_id)] = tf
    for caps in session["frames"]:
        for cam, f in caps.items():
            tfs = by_stamp[round(f.stamp_s * 1e9)]
            head = rig_tf.head_frame_id(cam)
            optical = f"{cam}_camera_optical"
            assert static[head].header.frame_id == rig_tf.NECK
            T = (
                to_T(tfs[(rig_tf.WORLD, rig_tf.BASE)])
                @ to_T(tfs[(rig_tf.BASE, rig_tf.NECK)])
                @ to_T(static[head])
                @ to_T(tfs[(head, optical)])
            )
            np.testing.assert_allclose(T, f.T_world_robot @ f.T_robot_cam, atol=1e-9)


def test_joint_states_and_pose_equal_the_rigs_readings(session):
    msgs = session["messages"]
    hist = session["history"]
    assert len(msgs["/joint_states"]) >= 3
    moved = False
    for _, m in msgs["/joint_states"]:
        for name, value in zip(m.name, m.position, strict=True):
            ts, vs = hist.series(name)
            # the joint's newest reading at the message's stamp (1 ns: the stamp's rounding)
            i = int(np.searchsorted(ts, ns(m.header) * 1e-9 + 1e-9, side="right")) - 1
            assert 0 <= i < len(ts), f"{name}: no reading at or before the message's stamp"
            assert value == pytest.approx(vs[i], abs=1e-12)
        moved |= dict(zip(m.name, m.position, strict=True))["left_pan_rad"] > 0.1
    assert moved, "the joint states never showed the commanded pan"
    poses = msgs["/pose_estimate"]
    assert poses and all(m.header.frame_id == "world" for _, m in poses)


def test_the_mission_logs_phase_detections_and_target_arrive(session):
    msgs = session["messages"]
    phases = [m.data for _, m in msgs["/mission/phase"]]
    assert phases == ["ALIGN", "ALIGN", "ALIGN", "END"]
    left = [m for _, m in msgs["/left/detections"]]
    scans = [m for m in left if m.ns in ("scan", "chosen")]
    assert [(m.position.x, m.position.y) for m in scans] == [
        (100.0, 50.0),
        (101.0, 50.0),
        (102.0, 50.0),
    ]
    assert [m.ns for m in scans] == ["scan", "scan", "chosen"]
    tracks = [m for m in left if m.ns == "track"]
    assert [m.position.y for m in tracks] == [120.0, 121.0, 122.0]
    # a track pixel annotates its own frame: stamped with that camera's image
    right = [m for _, m in msgs["/right/detections"] if m.ns == "track"]
    assert [ns(m.header) for m in right] == [
        round(caps["right"].stamp_s * 1e9) for caps in session["frames"]
    ]
    assert all(m.header.frame_id == "left_camera_optical" for m in left)
    targets = [m for _, m in msgs["/mission/target"]]
    world = [m for m in targets if m.ns == "track"]
    assert [(m.header.frame_id, m.pose.position.y) for m in world] == [
        ("world", 1.0),
        ("world", 2.0),
        ("world", 3.0),
    ]
    robot = [m for m in targets if m.ns == "detection"]
    assert [(m.header.frame_id, m.pose.position.z) for m in robot] == [
        ("base_link", 0.0),
        ("base_link", 0.2),
        ("base_link", 0.4),
    ]


def test_close_live_stops_the_server_and_leaves_the_rig_open(session):
    assert session["sim_still_open"] == (240, 320, 3)
    port = session["server"].port
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", port), timeout=2):
        pass


def test_nothing_is_encoded_without_a_subscriber():
    from synth.sim_rig import SimRig

    sim = SimRig("flat", "320x240", seed=0)
    rig, server = attach_live(sim.rig_view(), 0)
    try:
        assert server.port > 0 and server.url == f"ws://127.0.0.1:{server.port}"
        rig.capture()
        rig.wait(0.1)
        assert server.counts == {}
    finally:
        rig.close()


def test_max_frame_hz_thins_the_frames_shown_never_those_returned():
    """A cap of one frame per camera in 1000 wall seconds shows each camera's first frame
    only, and only the track pixels and target of that frame; the mission still gets
    every frame."""
    from synth.sim_rig import SimRig

    sim = SimRig("flat", "320x240", seed=0)
    server = LiveServer(0, spec=sim.spec).start()
    rig = LiveRig(sim.rig_view(), server, max_frame_hz=1e-3)
    log = MissionLog()
    rig.follow(log)

    async def run():
        async with FoxgloveClient(server.url) as client:
            await client.subscribe_all()
            await _wait_subscribed(server, list(client.channels_by_topic()))
            seqs = []
            for k in range(3):
                caps = rig.capture()
                seqs.append({c: f.seq for c, f in caps.items()})
                log.track.append(
                    TrackRecord(
                        stamp_s=caps["left"].stamp_s,
                        center_px={c: (10.0 * k, 5.0) for c in SIDES},
                        rho={},
                        lost={},
                        position_world_m=(1.0, float(k), 0.0),
                        range_m=1.0,
                        drive=(0.0, 0.0),
                        seq=seqs[-1],
                    )
                )
            rig.flush()
            await client.receive(
                lambda m: (
                    all(m[f"/{c}/image/compressed"] and m[f"/{c}/detections"] for c in SIDES)
                    and m["/mission/target"]
                )
            )
            return seqs, client.messages

    try:
        seqs, msgs = asyncio.run(run())
    finally:
        rig.close()
    assert [s["left"] for s in seqs] == [0, 1, 2]
    assert rig.shown == {"left": 1, "right": 1} and rig.skipped == {"left": 2, "right": 2}
    # what the server handed out (the client saw the first of each, above)
    assert server.counts["/left/image/compressed"] == server.counts["/right/camera_info"] == 1
    assert server.counts["/left/detections"] == server.counts["/mission/target"] == 1
    assert [m.position.x for _, m in msgs["/right/detections"]] == [0.0]


@pytest.mark.parametrize("background", [False, True])
def test_a_publication_that_fails_is_kept_never_raised(background):
    """A bad image (its size is not the intrinsics') fails to publish; the caller goes on."""
    from hw.optics import Intrinsics

    intr = Intrinsics(320, 240, 300.0, 300.0, 159.5, 119.5, 6.0, 3.2e-6)
    with LiveServer(0, background=background) as server:

        async def run():
            async with FoxgloveClient(server.url) as client:
                await client.subscribe_all()
                await _wait_subscribed(server, ["/left/image/compressed"])
                bad = np.zeros((10, 10, 3), np.uint8)
                server.submit(server.publish_image, "left", 1.0, bad, intr)
                good = np.zeros((240, 320, 3), np.uint8)
                server.submit(server.publish_image, "left", 2.0, good, intr)
                await client.receive(lambda m: m["/left/image/compressed"])
                return client.messages

        msgs = asyncio.run(run())
    assert server.errors == 1 and "10x10" in str(server.error)
    assert [ns(m.header) for _, m in msgs["/left/image/compressed"]] == [2_000_000_000]


def test_a_taken_port_is_refused_with_its_number():
    with LiveServer(0) as first:
        with pytest.raises(OSError, match=str(first.port)):
            LiveServer(first.port).start()


def test_bad_ports_are_refused():
    for bad in (-1, 65536, 1.5, True):
        with pytest.raises(ValueError, match="0..65535"):
            LiveServer(bad)


def test_importing_the_live_module_loads_no_sdk():
    code = "import sys, hw.recording.live; print('foxglove' in sys.modules, 'cv2' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_emulate_rig_live_serves_its_frames_and_truth(tmp_path):
    """`chameleon emulate rig --live 0` names its server in the ready line; a client gets
    both cameras' images at the readout size, the true joints and the target's truth."""
    import select
    import signal
    import threading
    import time
    import urllib.request

    root = ROOT
    with open(tmp_path / "stderr", "w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "cli.main", "emulate", "rig", "--scene", "flat",
             "--dir", str(tmp_path / "emu"), "--fps", "5", "--live", "0"],
            cwd=root, env=dict(os.environ, PYTHONPATH=str(root)),
            stdout=subprocess.PIPE, stderr=err, text=True,
        )  # fmt: skip
    try:
        ready, end = None, time.monotonic() + 120
        while ready is None and time.monotonic() < end and proc.poll() is None:
            if select.select([proc.stdout], [], [], 0.5)[0]:
                line = proc.stdout.readline()
                ready = json.loads(line) if line.startswith("{") else None
        assert ready is not None, (tmp_path / "stderr").read_text()[-2000:]
        assert ready["live"].startswith("ws://127.0.0.1:")
        # the cameras render only while a client watches their streams (lazy MJPEG)
        stop = threading.Event()

        def read(url):
            with urllib.request.urlopen(url, timeout=30) as stream:
                while not stop.is_set() and stream.read(4096):
                    pass

        readers = [
            threading.Thread(target=read, args=(u,), daemon=True) for u in ready["cameras"].values()
        ]
        for t in readers:
            t.start()

        async def watch():
            async with FoxgloveClient(ready["live"]) as client:
                await client.subscribe_all()
                await client.receive(
                    lambda m: (
                        all(len(m[f"/{c}/image/compressed"]) >= 2 for c in SIDES)
                        and m["/joint_states"]
                        and m["/mission/target"]
                        and m["/tf_static"]
                    ),
                    timeout_s=60,
                )
                return client.messages

        msgs = asyncio.run(watch())
        stop.set()
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = proc.wait()
    assert rc == 0, (tmp_path / "stderr").read_text()[-2000:]
    for cam in SIDES:
        for _, m in msgs[f"/{cam}/image/compressed"]:
            img = cv2.imdecode(np.frombuffer(bytes(m.data), np.uint8), cv2.IMREAD_COLOR)
            assert img.shape == (240, 320, 3) and m.header.frame_id == f"{cam}_camera_optical"
    # the truth the emulator recorded for the served frames is what the live view showed
    rows = [
        json.loads(x) for x in (tmp_path / "emu" / "truth" / "left.jsonl").read_text().splitlines()
    ]
    by_stamp = {round(r["stamp_s"] * 1e9): r for r in rows}
    for _, m in msgs["/left/image/compressed"]:
        assert ns(m.header) in by_stamp
    truth_mid = {round(r["mid_s"] * 1e9): r for r in rows}
    checked = 0
    for _, m in msgs["/joint_states"]:
        row = truth_mid.get(ns(m.header))
        if row is not None:
            assert dict(zip(m.name, m.position, strict=True)) == pytest.approx(row["joints"])
            checked += 1
    assert checked >= 1
    target = [m for _, m in msgs["/mission/target"] if m.ns == "truth"]
    row = truth_mid.get(ns(target[0].header)) or next(iter(truth_mid.values()))
    p = target[0].pose.position
    assert target[0].header.frame_id == "world"
    assert [p.x, p.y] == pytest.approx(row["target_world_m"][:2], abs=0.2)


@pytest.mark.parametrize(
    ("argv", "port"),
    [([], None), (["--live"], 8765), (["--live", "0"], 0), (["--live=9001"], 9001)],
)
def test_the_live_option_parses(argv, port):
    import argparse

    from cli.live_option import add_live_option

    p = argparse.ArgumentParser()
    add_live_option(p)
    assert p.parse_args(argv).live == port


@pytest.mark.parametrize("bad", ["-1", "65536", "x", "1.5"])
def test_the_live_option_refuses_bad_ports(bad, capsys):
    import argparse

    from cli.live_option import add_live_option

    p = argparse.ArgumentParser()
    add_live_option(p)
    with pytest.raises(SystemExit):
        p.parse_args([f"--live={bad}"])
    assert "--live takes a TCP port 0..65535" in capsys.readouterr().err


def test_emulate_rig_refuses_a_taken_live_port(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        r = subprocess.run(
            [sys.executable, "-m", "cli.main", "emulate", "rig", "--dir", str(tmp_path / "e"),
             "--live", str(port)],
            cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    assert r.returncode == 2 and f"--live {port}" in r.stderr and "in use" in r.stderr


def test_a_mission_seen_live_shows_its_phases_and_track(tmp_path):
    """A real mission on the SimRig through attach_live: the phases arrive in the order of
    the log's transitions, and the tracked target markers are the log's track positions."""
    from control.mission import Mission, MissionConfig
    from synth.sim_rig import SimRig

    sim = SimRig("flat", "320x240", seed=0)
    # every frame shown: which frames a wall-clock cap shows depends on the machine's speed
    rig, server = attach_live(sim.rig_view(), 0, max_frame_hz=None)

    async def run():
        async with FoxgloveClient(server.url) as client:
            await client.subscribe_all()
            await _wait_subscribed(server, list(client.channels_by_topic()))
            mission = Mission(rig, MissionConfig(track_frames=5))
            rig.follow(mission.log)
            log = mission.run()
            rig.flush()
            await client.receive(lambda m: any(x.data == "END" for _, x in m["/mission/phase"]))
            return log, client.messages

    try:
        log, msgs = asyncio.run(run())
    finally:
        rig.close()
    assert log.success, log.reason
    expected = [t.target if t.target is not None else "END" for t in log.transitions]
    assert [m.data for _, m in msgs["/mission/phase"]] == expected
    # every track step, in order
    shown = [
        (m.pose.position.x, m.pose.position.y, m.pose.position.z)
        for _, m in msgs["/mission/target"]
        if m.ns == "track"
    ]
    steps = iter(tuple(t.position_world_m) for t in log.track)
    assert len(shown) == len(log.track) > 0
    assert all(p in steps for p in shown), "track markers not the log's, in order"
    assert msgs["/left/image/compressed"] and msgs["/joint_states"] and msgs["/pose_estimate"]


@pytest.mark.slow
def test_chameleon_mission_live_serves_the_run(tmp_path):
    """`chameleon mission --live 0` prints its server's URL before the mission starts; a
    client sees the phases and both cameras while it runs, and the mission writes its file."""
    import time

    out = tmp_path / "m"
    cmd = [sys.executable, "-m", "cli.main", "mission", "--live", "0", "--frames", "400"]
    cmd += ["--no-progress", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    try:
        url, end = None, time.monotonic() + 120
        while url is None and time.monotonic() < end and proc.poll() is None:
            line = proc.stdout.readline()
            if line.startswith("live: "):
                url = line.split()[1]
        assert url is not None and url.startswith("ws://127.0.0.1:"), "no live line"

        async def watch():
            async with FoxgloveClient(url) as client:
                await client.subscribe_all()
                await client.receive(
                    lambda m: (
                        any(x.data == "TRACK" for _, x in m["/mission/phase"])
                        and m["/left/image/compressed"]
                        and m["/right/image/compressed"]
                    ),
                    timeout_s=120,
                )
                return client.messages

        msgs = asyncio.run(watch())
        proc.stdout.read()
        assert proc.wait(timeout=300) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    # the phases seen (from when the client joined) are the mission's, in its order
    order = ["SEARCH", "ALIGN", "ZOOM", "TRACK", "END"]
    seen = [m.data for _, m in msgs["/mission/phase"]]
    assert seen == sorted(seen, key=order.index) and "TRACK" in seen
    assert json.loads((out / "mission.json").read_text())["outcome"] == "success"
