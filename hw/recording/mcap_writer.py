"""Recordings as MCAP with ROS 2 message types, which Foxglove and the ROS 2 tools open.

`McapWriter(path)` writes a rosbag2 directory (``metadata.yaml`` and ``<name>.mcap``)
through rosbags with the ROS 2 Humble typestore, CDR-encoded (``ros2msg`` schemas):

=============================== =============================== ===========================
topic                           type                            frame_id
=============================== =============================== ===========================
``/<camera>/image/compressed``  sensor_msgs/msg/CompressedImage ``<camera>_camera_optical``
``/<camera>/camera_info``       sensor_msgs/msg/CameraInfo      ``<camera>_camera_optical``
``/joint_states``               sensor_msgs/msg/JointState      (none)
``/tf``, ``/tf_static``         tf2_msgs/msg/TFMessage          parent -> child frames
=============================== =============================== ===========================

An image and its CameraInfo share one header (stamp and frame_id). Stamps are the rig's
clock (s -> ns): for a frame, the start of its exposure; the message's log time equals its
header stamp. CompressedImage ``format`` is ``jpeg`` or ``png`` (RGB in memory, encoded
as the usual BGR-order JPEG/PNG). JointState names and units are the rig's (``*_rad``
radians, ``*_mm`` millimetres). Transforms are 4x4 ``T_parent_child`` matrices (the
child's frame mapped into the parent's), written as translation (m) and unit quaternion.

rosbags and OpenCV are imported when a writer is made, never by ``import hw``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from hw.optics import Intrinsics
from hw.recording.camera_info import camera_info_fields

IMAGE_FORMATS = ("jpeg", "png")


def optical_frame_id(camera: str) -> str:
    return f"{camera}_camera_optical"


def image_topic(camera: str) -> str:
    return f"/{camera}/image/compressed"


def camera_info_topic(camera: str) -> str:
    return f"/{camera}/camera_info"


def stamp_ns(stamp_s: float) -> int:
    """Seconds on the rig clock -> integer nanoseconds (>= 0)."""
    if not math.isfinite(stamp_s) or stamp_s < 0:
        raise ValueError(f"stamps must be finite and >= 0 s, got {stamp_s!r}")
    return int(round(stamp_s * 1e9))


def quaternion_xyzw(R: np.ndarray) -> tuple[float, float, float, float]:
    """A rotation matrix -> unit quaternion (x, y, z, w), w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        w, x = 0.25 * s, (R[2, 1] - R[1, 2]) / s
        y, z = (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x = (R[2, 1] - R[1, 2]) / s, 0.25 * s
        y, z = (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s
        y, z = 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s
        y, z = (R[1, 2] + R[2, 1]) / s, 0.25 * s
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return tuple(float(v) for v in q)


def _static_qos():
    """tf2's static broadcaster QoS: reliable, transient local, keep last 1, so that
    `ros2 bag play` hands the static transforms to subscribers that join late."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    return Qos(
        QosHistory.KEEP_LAST,
        1,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL,
        QosTime(0, 0),
        QosTime(0, 0),
        QosLiveliness.AUTOMATIC,
        QosTime(0, 0),
        False,
    )


class McapWriter:
    """A rosbag2 directory with one MCAP file (module doc). `path` must not exist yet."""

    def __init__(self, path: str | Path, image_format: str = "jpeg", jpeg_quality: int = 90):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        if image_format not in IMAGE_FORMATS:
            raise ValueError(f"image_format must be one of {IMAGE_FORMATS}, got {image_format!r}")
        if not 1 <= int(jpeg_quality) <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100, got {jpeg_quality!r}")
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists; MCAP recordings are never overwritten")
        self.image_format = image_format
        self.jpeg_quality = int(jpeg_quality)
        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self._writer = Writer(self.path, version=8, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self._closed = False

    @property
    def mcap_path(self) -> Path:
        """The .mcap file inside the rosbag2 directory."""
        return self.path / f"{self.path.name}.mcap"

    def _write(self, topic: str, msgtype: str, stamp: int, msg) -> None:
        conn = self._connections.get(topic)
        if conn is None:
            qos = [_static_qos()] if topic == "/tf_static" else []
            conn = self._writer.add_connection(
                topic, msgtype, typestore=self.ts, offered_qos_profiles=qos
            )
            self._connections[topic] = conn
        self._writer.write(conn, stamp, self.ts.serialize_cdr(msg, msgtype))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _header(self, stamp: int, frame_id: str):
        T = self.ts.types
        sec, nanosec = divmod(stamp, 1_000_000_000)
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
        )

    def write_image(
        self,
        camera: str,
        stamp_s: float,
        image_rgb: np.ndarray,
        intrinsics: Intrinsics,
        binning: int = 1,
        frame_id: str | None = None,
        encoded: bytes | None = None,
    ) -> None:
        """One frame: CompressedImage and its CameraInfo, same stamp and frame_id.
        `encoded`: the image already encoded in this writer's format (a file of exactly
        these pixels, e.g. a capture's PNG), stored as it is instead of encoding again."""
        import cv2

        img = np.asarray(image_rgb)
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"image must be HxWx3 uint8 RGB, got {img.dtype} {img.shape}")
        if (img.shape[1], img.shape[0]) != (intrinsics.width, intrinsics.height):
            raise ValueError(
                f"{camera}: image is {img.shape[1]}x{img.shape[0]} but the intrinsics are "
                f"for {intrinsics.width}x{intrinsics.height}"
            )
        stamp = stamp_ns(stamp_s)
        frame_id = frame_id or optical_frame_id(camera)
        T = self.ts.types
        if encoded is not None:
            magic = b"\x89PNG" if self.image_format == "png" else b"\xff\xd8"
            if not bytes(encoded[:4]).startswith(magic):
                raise ValueError(f"{camera}: the encoded image is not {self.image_format}")
            data = np.frombuffer(encoded, np.uint8)
        else:
            if self.image_format == "jpeg":
                ok, buf = cv2.imencode(
                    ".jpg", img[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality]
                )
            else:
                ok, buf = cv2.imencode(".png", img[:, :, ::-1])
            if not ok:
                raise ValueError(
                    f"{camera}: OpenCV could not encode the image as {self.image_format}"
                )
            data = np.frombuffer(buf.tobytes(), np.uint8)
        header = self._header(stamp, frame_id)
        msg = T["sensor_msgs/msg/CompressedImage"](
            header=header, format=self.image_format, data=data
        )
        self._write(image_topic(camera), "sensor_msgs/msg/CompressedImage", stamp, msg)
        f = camera_info_fields(intrinsics, binning=binning)
        info = T["sensor_msgs/msg/CameraInfo"](
            header=header,
            height=f["height"],
            width=f["width"],
            distortion_model=f["distortion_model"],
            d=np.array(f["d"], np.float64),
            k=np.array(f["k"], np.float64),
            r=np.array(f["r"], np.float64),
            p=np.array(f["p"], np.float64),
            binning_x=f["binning_x"],
            binning_y=f["binning_y"],
            roi=T["sensor_msgs/msg/RegionOfInterest"](
                x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
            ),
        )
        self._write(camera_info_topic(camera), "sensor_msgs/msg/CameraInfo", stamp, info)

    def write_joint_state(
        self,
        stamp_s: float,
        positions: Mapping[str, float],
        velocities: Mapping[str, float] | None = None,
        topic: str = "/joint_states",
    ) -> None:
        """Joint positions by name (rad, or mm for ``*_mm``), optionally velocities (/s)."""
        names = list(positions)
        vel = [] if velocities is None else [float(velocities[n]) for n in names]
        pos = [float(positions[n]) for n in names]
        if not all(map(math.isfinite, pos + vel)):
            raise ValueError(f"joint values must be finite, got {dict(positions)}")
        stamp = stamp_ns(stamp_s)
        msg = self.ts.types["sensor_msgs/msg/JointState"](
            header=self._header(stamp, ""),
            name=names,
            position=np.array(pos, np.float64),
            velocity=np.array(vel, np.float64),
            effort=np.array([], np.float64),
        )
        self._write(topic, "sensor_msgs/msg/JointState", stamp, msg)

    def write_transforms(
        self,
        stamp_s: float,
        transforms: Sequence[tuple[str, str, np.ndarray]],
        static: bool = False,
    ) -> None:
        """(parent, child, T_parent_child) transforms in one TFMessage on /tf or /tf_static."""
        T = self.ts.types
        stamp = stamp_ns(stamp_s)
        out = []
        for parent, child, M in transforms:
            M = np.asarray(M, dtype=float)
            if M.shape != (4, 4) or not np.all(np.isfinite(M)):
                raise ValueError(f"{parent}->{child}: T must be a finite 4x4 matrix")
            x, y, z, w = quaternion_xyzw(M[:3, :3])
            out.append(
                T["geometry_msgs/msg/TransformStamped"](
                    header=self._header(stamp, parent),
                    child_frame_id=child,
                    transform=T["geometry_msgs/msg/Transform"](
                        translation=T["geometry_msgs/msg/Vector3"](
                            x=float(M[0, 3]), y=float(M[1, 3]), z=float(M[2, 3])
                        ),
                        rotation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
                    ),
                )
            )
        topic = "/tf_static" if static else "/tf"
        self._write(topic, "tf2_msgs/msg/TFMessage", stamp, T["tf2_msgs/msg/TFMessage"](out))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.close()

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
