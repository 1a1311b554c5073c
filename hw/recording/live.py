"""Watching a rig live: a Foxglove WebSocket server on 127.0.0.1 (the ``foxglove-sdk``
package) serving the topics, frame ids and ROS 2 messages (CDR, ``ros2msg`` schemas) of the
MCAP recordings (hw.recording.topics, hw.recording.ros_messages), so Foxglove shows a
running mission as it shows its recording.

- `LiveServer`: the server and its publish methods: camera images (CompressedImage JPEG;
  CameraInfo with the image's header when the intrinsics change, to a new subscriber and
  every `INFO_PERIOD_S` else), /tf (pose estimate, neck, heads, cameras as
  hw.recording.rig_tf), /tf_static (sent again whenever a client subscribes to it: a
  WebSocket has no latched topics), /joint_states, /pose_estimate, the mission's phase,
  its detections (ImageMarker circles in the image) and its target (a sphere Marker in
  ``world`` when tracked, in ``base_link`` when detected).
- `LiveRig`: a `RigWrapper` that publishes the frames it returns (image, camera info,
  /tf at the frame's stamp, as the recordings do; at most `max_frame_hz` per camera and
  wall second, a real camera's rate) and, at most `state_rate_hz` per wall second, the
  newest joint readings and pose estimate; `follow(log)` publishes what a mission log
  gained (phase, detections, target) after each frame and wait.
- `attach_live(rig, port)`: both, for a mission runner.

Bounded: each client gets at most `backlog` queued messages and loses the oldest when it
falls behind (the mission never waits for a viewer); nothing is encoded for a topic nobody
subscribes to. Publishing runs on the caller's thread (about 0.4 ms of CPU a frame shown,
with its camera info and /tf: benchmarks/bench_live.py), or with ``background=True`` on a publisher
thread behind a bounded queue (the emulated rig's camera threads, whose timing matters).
The rates are on the wall clock: they bound what a viewer is sent, never what the
mission does. Stamps are the rig clock (s -> ns), the message log time equals its header
stamp. The server stops on `close()` (and at interpreter exit, by the SDK).

``foxglove`` (and rosbags, OpenCV) load when a server starts, never by ``import hw``. The
SDK speaks the ``foxglove.sdk.v1`` WebSocket subprotocol (the successor of
``foxglove.websocket.v1``: the same advertise/subscribe messages and binary message-data
frames), which Foxglove's app opens at ``ws://127.0.0.1:PORT``.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Mapping, Sequence

import numpy as np

from hw.interface import (
    SETTLE_TOL_MM,
    SETTLE_TOL_RAD,
    SETTLE_WINDOW_S,
    Frame,
    JointState,
    Rig,
    RigWrapper,
    StereoPair,
)
from hw.kinematics import RigKinematics
from hw.optics import Intrinsics
from hw.recording import topics
from hw.recording.rig_tf import joint_transforms, pose_transform, static_transforms
from hw.spec import SIDES, RigSpec

#: the Foxglove app's default port, what `--live` without a number serves on
DEFAULT_PORT = 8765
#: queued messages per client before the oldest are dropped (about 2 s of both cameras,
#: their camera info, /tf and joint states at 30 fps)
DEFAULT_BACKLOG = 512
#: publications queued for the publisher thread before the oldest are dropped (a few
#: frames of both cameras with their state)
DEFAULT_QUEUE_LEN = 64
#: frames shown per camera and wall second at most: a viewer's rate (half the sensor's 30
#: fps), so that a simulated mission running faster than real time costs no more than one
#: on the robot; the frames between are left out of the live view (images, camera info and
#: their /tf), never out of the mission
DEFAULT_MAX_FRAME_HZ = 15.0
#: shown frames remembered to place a mission log's track pixels on their images
SHOWN_FRAMES_KEPT = 64
#: wall seconds between CameraInfo messages of a camera whose intrinsics do not change (a
#: change, and a new subscriber, get one with the next image)
INFO_PERIOD_S = 1.0
#: joint states and pose estimate per wall second at most
DEFAULT_STATE_HZ = 10.0
#: JPEG quality of live images: a viewer's, not a recording's
DEFAULT_JPEG_QUALITY = 80

#: marker colours (r, g, b, a)
SCAN_RGBA = (1.0, 0.85, 0.0, 1.0)
CHOSEN_RGBA = (0.0, 1.0, 0.2, 1.0)
TRACK_RGBA = (1.0, 0.0, 1.0, 1.0)
TRUTH_RGBA = (0.2, 0.6, 1.0, 1.0)
#: ImageMarker circle radius (px) and target sphere diameter (m)
MARKER_RADIUS_PX = 12.0
TARGET_DIAMETER_M = 0.3


def check_port(port: int) -> int:
    """A TCP port 0..65535 (0: the system picks a free one)."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"the live port must be an integer 0..65535 (0: any free), got {port!r}")
    return port


class LiveServer:
    """A Foxglove WebSocket server on 127.0.0.1:`port` (0: a free port; `port` after
    `start()` is the bound one) for a rig with `spec` and `cameras` (module doc)."""

    def __init__(
        self,
        port: int = DEFAULT_PORT,
        spec: RigSpec | None = None,
        cameras: tuple[str, ...] = SIDES,
        jpeg_quality: int = DEFAULT_JPEG_QUALITY,
        backlog: int = DEFAULT_BACKLOG,
        name: str = "chameleon rig",
        queue_len: int = DEFAULT_QUEUE_LEN,
        background: bool = False,
    ):
        self.requested_port = check_port(port)
        if not 1 <= int(jpeg_quality) <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100, got {jpeg_quality!r}")
        if int(backlog) < 1:
            raise ValueError(f"backlog must be >= 1 message, got {backlog!r}")
        if int(queue_len) < 1:
            raise ValueError(f"queue_len must be >= 1, got {queue_len!r}")
        self.spec = spec or RigSpec()
        self.kin = RigKinematics(self.spec)
        self.cameras = tuple(cameras)
        self.jpeg_quality = int(jpeg_quality)
        self.backlog = int(backlog)
        self.name = name
        self.port: int | None = None
        #: messages handed to the server, by topic (sent to every subscribed client)
        self.counts: dict[str, int] = {}
        self._server = None
        self._ctx = None
        self._channels: dict[str, object] = {}
        self._lock = threading.Lock()
        self.background = bool(background)
        self._queue: deque = deque(maxlen=int(queue_len))
        self._wake = threading.Event()
        self._stopping = False
        self._worker: threading.Thread | None = None
        self._busy = False
        #: CPU seconds the publisher thread spent publishing (with `background`)
        self.cpu_s = 0.0
        #: publications dropped because the publisher fell `queue_len` behind
        self.dropped = 0
        #: the first error a queued publication raised (the rest are counted in `errors`)
        self.error: BaseException | None = None
        self.errors = 0
        self._static_due = True
        #: topics a client subscribed to since they were last sent (CameraInfo)
        self._fresh: set[str] = set()
        self._info_sent: dict[str, tuple[Intrinsics, float]] = {}
        self._marker_id = 0
        self._msgs = None

    # -- life cycle ---------------------------------------------------------------------
    def start(self) -> LiveServer:
        import foxglove

        from hw.recording.ros_messages import RosMessages

        self._msgs = RosMessages()
        self._warm_up()
        self._ctx = ctx = foxglove.Context()  # the channels and server live while it does
        for topic, msgtype in topics.live_topics(self.cameras).items():
            schema = foxglove.Schema(
                name=msgtype, encoding="ros2msg", data=self._msgs.msgdef(msgtype).encode()
            )
            self._channels[topic] = foxglove.Channel(
                topic, schema=schema, message_encoding="cdr", context=ctx
            )
        try:
            self._server = foxglove.start_server(
                name=self.name,
                host="127.0.0.1",
                port=self.requested_port,
                context=ctx,
                server_listener=_listener(self),
                message_backlog_size=self.backlog,
            )
        except Exception as exc:  # the SDK raises its own error type for a taken port
            for ch in self._channels.values():
                ch.close()
            raise OSError(
                f"cannot serve the live view on 127.0.0.1:{self.requested_port}: {exc}"
            ) from None
        self.port = int(self._server.port)
        if self.background:
            self._worker = threading.Thread(target=self._work, name="live-publisher", daemon=True)
            self._worker.start()
        return self

    def _warm_up(self) -> None:
        """Serialise one message of each type: rosbags compiles a type's serialiser on its
        first use (~60 ms for all of them), which would otherwise fall on the first frames."""
        from hw.optics import Intrinsics

        m, h = self._msgs, self._msgs.header(0, "")
        samples = {
            topics.COMPRESSED_IMAGE: m.compressed_image(h, "jpeg", b"\xff\xd8"),
            topics.CAMERA_INFO: m.camera_info(
                h, Intrinsics(4, 4, 100.0, 100.0, 1.5, 1.5, 6.0, 3.2e-6)
            ),
            topics.JOINT_STATE: m.joint_state(0, {"neck_pan_rad": 0.0}),
            topics.TF_MESSAGE: m.tf_message(0, [("a", "b", np.eye(4))]),
            topics.POSE_STAMPED: m.pose_stamped(0, "a", np.eye(4)),
            topics.IMAGE_MARKER: m.image_marker(h, "", 0, (0.0, 0.0), 1.0, (0, 0, 0, 0)),
            topics.MARKER: m.sphere_marker(h, "", 0, (0.0, 0.0, 0.0), 1.0, (0, 0, 0, 0)),
            topics.STRING: m.string(""),
        }
        for msgtype, msg in samples.items():
            m.cdr(msg, msgtype)

    # -- the publisher thread -----------------------------------------------------------
    def submit(self, publish, *args) -> None:
        """Run `publish(*args)` (one of the publish methods): now, or with `background` on
        the publisher thread, so that encoding and sending cost the caller a queue append
        (its queue holds `queue_len` publications; when it is full the oldest goes, counted
        in `dropped`; the arguments must not change afterwards: frames are immutable).
        Either way an error is kept (`error`, `errors`), never raised: a viewer's problem
        never stops a run."""
        if self._server is None or self._stopping:
            return
        if not self.background:
            self._run(publish, args)
            return
        with self._lock:
            if len(self._queue) == self._queue.maxlen:
                self.dropped += 1
            self._queue.append((publish, args))
        self._wake.set()

    def drain(self, timeout_s: float = 5.0) -> bool:
        """Wait (wall clock) until the queued publications have gone; True if they did."""
        end = time.monotonic() + timeout_s
        while self._queue or self._busy:
            if time.monotonic() > end or self._worker is None or not self._worker.is_alive():
                return False
            time.sleep(0.005)
        return True

    def _work(self) -> None:
        while True:
            self._wake.wait()
            self._wake.clear()
            while True:
                with self._lock:
                    if not self._queue:
                        break
                    publish, args = self._queue.popleft()
                    self._busy = True
                t0 = time.thread_time()
                try:
                    self._run(publish, args)
                finally:
                    self.cpu_s += time.thread_time() - t0
                    self._busy = False
            if self._stopping:
                return

    def _run(self, publish, args) -> None:
        try:
            publish(*args)
        except Exception as exc:  # noqa: BLE001 - a viewer's problem never stops a run
            with self._lock:
                self.errors += 1
                if self.error is None:
                    self.error = exc

    @property
    def url(self) -> str:
        """ws://127.0.0.1:PORT, what Foxglove opens (Open connection > Foxglove WebSocket)."""
        if self.port is None:
            raise RuntimeError("the live server has not started")
        return f"ws://127.0.0.1:{self.port}"

    def close(self, drain_s: float = 2.0) -> None:
        """Send what is queued (for at most `drain_s` wall seconds), then stop the
        publisher and the server (idempotent)."""
        if self._server is not None and not self._stopping:
            self.drain(drain_s)
        self._stopping = True
        self._wake.set()
        if self._worker is not None:
            self._worker.join(timeout=drain_s)
        server, self._server = self._server, None
        if server is not None:
            server.stop()
            for ch in self._channels.values():
                ch.close()
            self._ctx = None

    def __enter__(self) -> LiveServer:
        return self if self._server is not None else self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- publishing -----------------------------------------------------------------------
    def has_subscribers(self, topic: str) -> bool:
        """Whether some client subscribes to `topic` now."""
        ch = self._channels.get(topic)
        return self._server is not None and ch is not None and ch.has_sinks()

    def _log(self, topic: str, msgtype: str, stamp: int, msg) -> None:
        self._channels[topic].log(self._msgs.cdr(msg, msgtype), log_time=stamp)
        with self._lock:
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def _next_id(self) -> int:
        with self._lock:
            self._marker_id += 1
            return self._marker_id

    def publish_frame(self, frame: Frame) -> None:
        """A rig frame: its image and camera info, and on /tf its pose estimate and joints,
        all at its start of exposure (as hw.recording.rig_mcap records it)."""
        self.publish_image(frame.camera, frame.stamp_s, frame.image, frame.intrinsics)
        self.publish_transforms(frame.stamp_s, frame.joints, frame.T_world_robot)

    def publish_image(
        self, camera: str, stamp_s: float, image_rgb: np.ndarray, intrinsics: Intrinsics
    ) -> None:
        """One camera's HxWx3 uint8 RGB image (JPEG) and, when due (module doc), its
        CameraInfo with the same header (`stamp_s` rig clock, ``<camera>_camera_optical``):
        a viewer's latest CameraInfo is always the one of the image it shows."""
        from hw.recording.ros_messages import check_image, encode_image, stamp_ns

        image_t, info_t = topics.image_topic(camera), topics.camera_info_topic(camera)
        want_image, want_info = self.has_subscribers(image_t), self.has_subscribers(info_t)
        if not (want_image or want_info):
            return
        img = check_image(camera, image_rgb, intrinsics)
        stamp = stamp_ns(stamp_s)
        header = self._msgs.header(stamp, topics.optical_frame_id(camera))
        if want_image:
            data = encode_image(camera, img, "jpeg", self.jpeg_quality)
            msg = self._msgs.compressed_image(header, "jpeg", data)
            self._log(image_t, topics.COMPRESSED_IMAGE, stamp, msg)
        if want_info:
            # on a change, to a new subscriber, and at least every INFO_PERIOD_S otherwise
            now = time.monotonic()
            with self._lock:
                last = self._info_sent.get(camera)
                due = (
                    info_t in self._fresh
                    or last is None
                    or last[0] != intrinsics
                    or now - last[1] >= INFO_PERIOD_S
                )
                if due:
                    self._fresh.discard(info_t)
                    self._info_sent[camera] = (intrinsics, now)
            if due:
                info = self._msgs.camera_info(header, intrinsics)
                self._log(info_t, topics.CAMERA_INFO, stamp, info)

    def publish_transforms(
        self,
        stamp_s: float,
        joints: JointState | None = None,
        T_world_robot: np.ndarray | None = None,
    ) -> None:
        """On /tf at `stamp_s`: world -> base_link (`T_world_robot`, the pose estimate) and
        the joints' transforms (hw.recording.rig_tf); /tf_static when a client is new."""
        from hw.recording.ros_messages import stamp_ns

        stamp = stamp_ns(stamp_s)
        with self._lock:
            static_due, self._static_due = self._static_due, False
        if static_due and self.has_subscribers(topics.TF_STATIC):
            msg = self._msgs.tf_message(stamp, static_transforms(self.kin, self.cameras))
            self._log(topics.TF_STATIC, topics.TF_MESSAGE, stamp, msg)
        if not self.has_subscribers(topics.TF):
            return
        tfs = [] if joints is None else joint_transforms(self.kin, joints, self.cameras)
        if T_world_robot is not None:
            tfs.insert(0, pose_transform(T_world_robot))
        if tfs:
            self._log(topics.TF, topics.TF_MESSAGE, stamp, self._msgs.tf_message(stamp, tfs))

    def publish_joints(self, stamp_s: float, joints: JointState | Mapping[str, float]) -> None:
        """Joint positions by name (rad; ``*_focal_mm`` mm) on /joint_states."""
        if not self.has_subscribers(topics.JOINT_STATES):
            return
        from hw.recording.ros_messages import stamp_ns

        positions = joints.as_dict() if isinstance(joints, JointState) else dict(joints)
        stamp = stamp_ns(stamp_s)
        msg = self._msgs.joint_state(stamp, positions)
        self._log(topics.JOINT_STATES, topics.JOINT_STATE, stamp, msg)

    def publish_pose(self, stamp_s: float, T_world_robot: np.ndarray) -> None:
        """The robot's pose estimate (4x4 T_world_robot) on /pose_estimate, in ``world``."""
        if not self.has_subscribers(topics.POSE_ESTIMATE):
            return
        from hw.recording.ros_messages import stamp_ns

        stamp = stamp_ns(stamp_s)
        msg = self._msgs.pose_stamped(stamp, topics.WORLD, T_world_robot)
        self._log(topics.POSE_ESTIMATE, topics.POSE_STAMPED, stamp, msg)

    def publish_phase(self, phase: str, stamp_s: float) -> None:
        """The mission's phase (SEARCH, SHIFT, ALIGN, ZOOM, TRACK; END when it ends) on
        /mission/phase from `stamp_s` (rig clock) on."""
        if not self.has_subscribers(topics.MISSION_PHASE):
            return
        from hw.recording.ros_messages import stamp_ns

        stamp = stamp_ns(stamp_s)
        self._log(topics.MISSION_PHASE, topics.STRING, stamp, self._msgs.string(phase))

    def publish_detection(
        self,
        camera: str,
        stamp_s: float,
        center_px: tuple[float, float],
        ns: str = "scan",
        rgba: Sequence[float] = SCAN_RGBA,
    ) -> None:
        """A detection or track pixel (OpenCV pixels) in the image of `camera` exposed at
        `stamp_s`: a circle on /<camera>/detections, namespace `ns` (scan, chosen,
        detection, track, truth)."""
        topic = topics.detections_topic(camera)
        if not self.has_subscribers(topic):
            return
        from hw.recording.ros_messages import stamp_ns

        stamp = stamp_ns(stamp_s)
        header = self._msgs.header(stamp, topics.optical_frame_id(camera))
        msg = self._msgs.image_marker(
            header, ns, self._next_id(), center_px, MARKER_RADIUS_PX, rgba
        )
        self._log(topic, topics.IMAGE_MARKER, stamp, msg)

    def publish_target(
        self,
        stamp_s: float,
        position_m: Sequence[float],
        frame_id: str = topics.WORLD,
        ns: str = "track",
        rgba: Sequence[float] = TRACK_RGBA,
    ) -> None:
        """The target's position (m) in `frame_id` (``world``: tracked; ``base_link``: a
        detection's estimate at exposure) as a sphere on /mission/target."""
        if not self.has_subscribers(topics.MISSION_TARGET):
            return
        from hw.recording.ros_messages import stamp_ns

        stamp = stamp_ns(stamp_s)
        header = self._msgs.header(stamp, frame_id)
        msg = self._msgs.sphere_marker(
            header, ns, self._next_id(), position_m, TARGET_DIAMETER_M, rgba
        )
        self._log(topics.MISSION_TARGET, topics.MARKER, stamp, msg)


def _listener(server: LiveServer):
    """The SDK's server listener: a new /tf_static subscriber gets the mounts again."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client, channel) -> None:
            with server._lock:
                if channel.topic == topics.TF_STATIC:
                    server._static_due = True
                else:
                    server._fresh.add(channel.topic)

    return Listener()


class LiveRig(RigWrapper):
    """Forwards to `inner` and publishes on `server` the frames it returns (at most
    `max_frame_hz` per camera and wall second; None: every one) and, at most
    `state_rate_hz` per wall second (after frames and waits), the newest joint readings
    (/joint_states, /tf) and the pose estimate (/pose_estimate, /tf), each at its own
    stamp. `follow(log)` adds a mission log's phase, detections and target (read after
    each frame and wait). `close()` flushes the log and stops the server too."""

    def __init__(
        self,
        inner: Rig,
        server: LiveServer,
        max_frame_hz: float | None = DEFAULT_MAX_FRAME_HZ,
        state_rate_hz: float = DEFAULT_STATE_HZ,
    ):
        super().__init__(inner)
        for name, v in (("max_frame_hz", max_frame_hz), ("state_rate_hz", state_rate_hz)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        self.server = server
        self.frame_period_s = 0.0 if max_frame_hz is None else 1.0 / float(max_frame_hz)
        self.state_period_s = 1.0 / float(state_rate_hz)
        self._last_state_s = -math.inf
        self._last_frame_s: dict[str, float] = {}
        #: frames shown and frames left out by `max_frame_hz`, by camera
        self._shown_frames: dict[tuple[str, int], float] = {}  # (camera, seq) -> stamp_s
        self.shown: dict[str, int] = {}
        self.skipped: dict[str, int] = {}
        self._log = None
        self._seen: dict[str, int] = {}

    # -- frames -----------------------------------------------------------------------------
    def frame(self, camera: str, timeout_s: float = 1.0) -> Frame:
        f = self.inner.frame(camera, timeout_s)
        now = time.monotonic()
        if now - self._last_frame_s.get(f.camera, -math.inf) >= self.frame_period_s:
            self._last_frame_s[f.camera] = now
            self.shown[f.camera] = self.shown.get(f.camera, 0) + 1
            self._shown_frames[f.key] = f.stamp_s
            if len(self._shown_frames) > SHOWN_FRAMES_KEPT:
                del self._shown_frames[next(iter(self._shown_frames))]
            self.server.submit(self.server.publish_frame, f)
        else:
            self.skipped[f.camera] = self.skipped.get(f.camera, 0) + 1
        self._publish_state()
        self.flush()
        return f

    def capture(self, cameras: tuple[str, ...] = SIDES, timeout_s: float = 1.0) -> dict:
        return Rig.capture(self, cameras, timeout_s)

    def capture_pair(
        self, timeout_s: float = 1.0, max_skew_s: float = 0.02, max_grabs: int = 8
    ) -> StereoPair:
        return Rig.capture_pair(self, timeout_s, max_skew_s, max_grabs)

    def wait(self, duration_s: float) -> None:
        self.inner.wait(duration_s)
        self._publish_state()
        self.flush()

    def wait_settled(
        self,
        targets=None,
        timeout_s=10.0,
        tol_rad=SETTLE_TOL_RAD,
        window_s=SETTLE_WINDOW_S,
        tol_mm=SETTLE_TOL_MM,
        poll_s=1.0 / 30.0,
    ) -> bool:
        # the base class's loop, so that its waits publish the joints as they settle
        return Rig.wait_settled(self, targets, timeout_s, tol_rad, window_s, tol_mm, poll_s)

    def close(self) -> None:
        try:
            self.flush()
            self.inner.close()
        finally:
            self.server.close()

    def close_live(self) -> None:
        """Publish what the followed log still holds and stop the server, leaving the
        wrapped rig open (for a runner that closes its rig itself)."""
        try:
            self.flush()
        finally:
            self.server.close()

    # -- state --------------------------------------------------------------------------------
    def _publish_state(self) -> None:
        s = self.server
        if not (
            s.has_subscribers(topics.JOINT_STATES)
            or s.has_subscribers(topics.TF)
            or s.has_subscribers(topics.POSE_ESTIMATE)
        ):
            return
        now = time.monotonic()
        if now - self._last_state_s < self.state_period_s:
            return
        self._last_state_s = now
        # state(), not readings(): a rig view hands out readings() as a copy of the history
        st = self.inner.state()
        pose = self.inner.pose_estimate()
        s.submit(self._send_state, st, pose)

    def _send_state(self, st, pose) -> None:
        """(publisher thread) the newest readings (at the newest one's stamp) and the pose
        estimate (at its stamp)."""
        s = self.server
        if st.ages_s:
            stamp = st.stamp_s - min(st.ages_s.values())
            positions = {j: v for j, v in st.positions.as_dict().items() if j in st.ages_s}
            s.publish_joints(stamp, positions)
            s.publish_transforms(stamp, JointState(**positions))
        s.publish_pose(pose.stamp_s, pose.T_world_robot)
        s.publish_transforms(pose.stamp_s, T_world_robot=pose.T_world_robot)

    # -- the mission --------------------------------------------------------------------------
    def follow(self, log) -> None:
        """Publish what `log` gains (a control.mission_log.MissionLog, read by its fields
        only: `transitions`, `scan_detections`, `detections`, `track`) after every frame
        and wait, and at `flush()`/`close()`: each transition's phase on /mission/phase;
        scan detections (namespace scan; chosen) and track pixels (track) on
        /<camera>/detections; the detection's robot-frame estimate (detection, in
        ``base_link``) and the tracked world position (track, ``world``) on
        /mission/target."""
        self._log = log
        self._seen = {}

    def _new(self, name: str) -> list:
        items = getattr(self._log, name)
        start = self._seen.get(name, 0)
        if len(items) < start:  # a new log: read it from the start
            start = 0
        self._seen[name] = len(items)
        return items[start:]

    def flush(self) -> None:
        """Publish what the followed log gained since the last flush."""
        if self._log is None:
            return
        names = ("transitions", "scan_detections", "detections", "track")
        new = {name: self._new(name) for name in names}
        # a track record's pixels annotate its frames: only those shown are sent, at their
        # stamps (a record that names no frame is sent at its own stamp)
        tracks = []
        for t in new["track"]:
            seq = getattr(t, "seq", None) or {}
            if not seq:
                tracks.append((t, {c: t.stamp_s for c in t.center_px}))
                continue
            stamps = {
                c: self._shown_frames[(c, seq[c])]
                for c in t.center_px
                if (c, seq.get(c)) in self._shown_frames
            }
            if any((c, n) in self._shown_frames for c, n in seq.items()):
                tracks.append((t, stamps))  # its target too, when one of its frames shows
        new["track"] = tracks
        if any(new.values()):
            self.server.submit(self._send_log, new)

    def _send_log(self, new: dict[str, list]) -> None:
        """(publisher thread) the log's new records (frozen dataclasses), in stamp order
        (a flush holds the phase that ended and the frames before it)."""
        s = self.server
        out = []  # (stamp_s, order, publish, args)
        for t in new["transitions"]:
            phase = t.target if t.target is not None else "END"
            out.append((t.stamp_s, len(out), s.publish_phase, (phase, t.stamp_s)))
        for d in new["scan_detections"]:
            ns, rgba = ("chosen", CHOSEN_RGBA) if d.chosen else ("scan", SCAN_RGBA)
            args = (d.camera, d.stamp_s, d.center_px, ns, rgba)
            out.append((d.stamp_s, len(out), s.publish_detection, args))
        for d in new["detections"]:
            args = (d.stamp_s, d.position_robot_m, topics.BASE, "detection", CHOSEN_RGBA)
            out.append((d.stamp_s, len(out), s.publish_target, args))
        for t, stamps in new["track"]:
            for cam, stamp_s in stamps.items():
                args = (cam, stamp_s, t.center_px[cam], "track", TRACK_RGBA)
                out.append((t.stamp_s, len(out), s.publish_detection, args))
            args = (t.stamp_s, t.position_world_m, topics.WORLD, "track", TRACK_RGBA)
            out.append((t.stamp_s, len(out), s.publish_target, args))
        for _, _, publish, args in sorted(out, key=lambda x: x[:2]):
            publish(*args)


def attach_live(
    rig: Rig,
    port: int = DEFAULT_PORT,
    max_frame_hz: float | None = DEFAULT_MAX_FRAME_HZ,
    **server_options,
) -> tuple[LiveRig, LiveServer]:
    """(the rig wrapped to publish live, its started server on 127.0.0.1:`port`; 0: a
    free port, `server.port` the bound one). Wrap the rig the mission drives, then
    ``rig.follow(mission.log)``; `rig.close()` or `server.close()` stops the server.
    `max_frame_hz`: LiveRig's; `server_options`: LiveServer's keyword arguments."""
    server = LiveServer(port, spec=rig.spec, **server_options).start()
    return LiveRig(rig, server, max_frame_hz=max_frame_hz), server
