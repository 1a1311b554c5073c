"""Recordings as MCAP with ROS 2 message types, which Foxglove and the ROS 2 tools open.

`McapWriter(path)` writes a rosbag2 directory (``metadata.yaml`` and ``<name>.mcap``)
through rosbags with the ROS 2 Humble typestore, CDR-encoded (``ros2msg`` schemas); the
topic names, frame ids and types are hw.recording.topics' (its docstring has the table:
the camera images and CameraInfo, ``/joint_states``, ``/tf`` and ``/tf_static``), the
messages hw.recording.ros_messages' (the live view, hw.recording.live, serves the same).

An image and its CameraInfo share one header (stamp and frame_id). Stamps are the rig's
clock (s -> ns): for a frame, the start of its exposure; the message's log time equals its
header stamp. CompressedImage ``format`` is ``jpeg`` or ``png`` (RGB in memory, encoded
as the usual BGR-order JPEG/PNG). JointState names and units are the rig's (``*_rad``
radians, ``*_mm`` millimetres). Transforms are 4x4 ``T_parent_child`` matrices (the
child's frame mapped into the parent's), written as translation (m) and unit quaternion.

rosbags and OpenCV are imported when a writer is made, never by ``import hw``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from hw.optics import Intrinsics
from hw.recording import topics
from hw.recording.ros_messages import (  # noqa: F401 - stamp_ns, quaternion_xyzw: public here
    IMAGE_FORMATS,
    RosMessages,
    check_encoded,
    check_image,
    encode_image,
    quaternion_xyzw,
    stamp_ns,
)
from hw.recording.topics import camera_info_topic, image_topic, optical_frame_id  # noqa: F401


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

        if image_format not in IMAGE_FORMATS:
            raise ValueError(f"image_format must be one of {IMAGE_FORMATS}, got {image_format!r}")
        if not 1 <= int(jpeg_quality) <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100, got {jpeg_quality!r}")
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists; MCAP recordings are never overwritten")
        self.image_format = image_format
        self.jpeg_quality = int(jpeg_quality)
        self.msgs = RosMessages()
        self.ts = self.msgs.ts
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
            qos = [_static_qos()] if topic == topics.TF_STATIC else []
            conn = self._writer.add_connection(
                topic, msgtype, typestore=self.ts, offered_qos_profiles=qos
            )
            self._connections[topic] = conn
        self._writer.write(conn, stamp, self.ts.serialize_cdr(msg, msgtype))
        self.counts[topic] = self.counts.get(topic, 0) + 1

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
        img = check_image(camera, image_rgb, intrinsics)
        stamp = stamp_ns(stamp_s)
        frame_id = frame_id or optical_frame_id(camera)
        if encoded is not None:
            check_encoded(camera, encoded, self.image_format)
            data = bytes(encoded)
        else:
            data = encode_image(camera, img, self.image_format, self.jpeg_quality)
        header = self.msgs.header(stamp, frame_id)
        msg = self.msgs.compressed_image(header, self.image_format, data)
        self._write(image_topic(camera), topics.COMPRESSED_IMAGE, stamp, msg)
        info = self.msgs.camera_info(header, intrinsics, binning)
        self._write(camera_info_topic(camera), topics.CAMERA_INFO, stamp, info)

    def write_joint_state(
        self,
        stamp_s: float,
        positions: Mapping[str, float],
        velocities: Mapping[str, float] | None = None,
        topic: str = topics.JOINT_STATES,
    ) -> None:
        """Joint positions by name (rad, or mm for ``*_mm``), optionally velocities (/s)."""
        stamp = stamp_ns(stamp_s)
        msg = self.msgs.joint_state(stamp, positions, velocities)
        self._write(topic, topics.JOINT_STATE, stamp, msg)

    def write_transforms(
        self,
        stamp_s: float,
        transforms: Sequence[tuple[str, str, np.ndarray]],
        static: bool = False,
    ) -> None:
        """(parent, child, T_parent_child) transforms in one TFMessage on /tf or /tf_static."""
        stamp = stamp_ns(stamp_s)
        topic = topics.TF_STATIC if static else topics.TF
        self._write(topic, topics.TF_MESSAGE, stamp, self.msgs.tf_message(stamp, transforms))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.close()

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
