"""The ROS 2 messages of the rig's recordings and live view, built once for both
(hw.recording.mcap_writer writes them to MCAP, hw.recording.live serves them to Foxglove):
rosbags' typed messages of the ROS 2 Humble typestore, CDR-encoded, with ``ros2msg``
schemas (`msgdef`).

Stamps are integer nanoseconds on the rig clock (`stamp_ns`). Transforms are 4x4
``T_parent_child`` matrices (the child's frame mapped into the parent's), written as
translation (m) and unit quaternion (x, y, z, w). Images are HxWx3 uint8 RGB in memory,
encoded as the usual BGR-order JPEG/PNG. rosbags and OpenCV load when first used, never by
``import hw``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from hw.optics import Intrinsics
from hw.recording import topics
from hw.recording.camera_info import camera_info_fields

IMAGE_FORMATS = ("jpeg", "png")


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


def check_image(camera: str, image_rgb: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """The image as an array, after checking it is HxWx3 uint8 of the intrinsics' size."""
    img = np.asarray(image_rgb)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be HxWx3 uint8 RGB, got {img.dtype} {img.shape}")
    if (img.shape[1], img.shape[0]) != (intrinsics.width, intrinsics.height):
        raise ValueError(
            f"{camera}: image is {img.shape[1]}x{img.shape[0]} but the intrinsics are "
            f"for {intrinsics.width}x{intrinsics.height}"
        )
    return img


def encode_image(camera: str, img_rgb: np.ndarray, image_format: str, jpeg_quality: int) -> bytes:
    """RGB image -> JPEG (`jpeg_quality` 1..100) or PNG file bytes (OpenCV, BGR order)."""
    import cv2

    # cvtColor gives OpenCV a contiguous BGR image: a reversed-stride view costs it a slow
    # copy (measured 0.31 ms against 0.13 ms for a 320x240 JPEG)
    bgr = cv2.cvtColor(np.ascontiguousarray(img_rgb), cv2.COLOR_RGB2BGR)
    if image_format == "jpeg":
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
    else:
        ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise ValueError(f"{camera}: OpenCV could not encode the image as {image_format}")
    return buf.tobytes()


def check_encoded(camera: str, encoded: bytes, image_format: str) -> None:
    magic = b"\x89PNG" if image_format == "png" else b"\xff\xd8"
    if not bytes(encoded[:4]).startswith(magic):
        raise ValueError(f"{camera}: the encoded image is not {image_format}")


class RosMessages:
    """Builds the messages (module doc) with one ROS 2 Humble typestore."""

    def __init__(self):
        from rosbags.typesys import Stores, get_typestore

        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.T = self.ts.types

    def msgdef(self, msgtype: str) -> str:
        """The ``ros2msg`` schema text of `msgtype` (as rosbags' MCAP writer stores it)."""
        return self.ts.generate_msgdef(msgtype, ros_version=2)[0]

    def cdr(self, msg, msgtype: str) -> bytes:
        return bytes(self.ts.serialize_cdr(msg, msgtype))

    def header(self, stamp: int, frame_id: str):
        sec, nanosec = divmod(stamp, 1_000_000_000)
        T = self.T
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
        )

    def compressed_image(self, header, image_format: str, data: bytes):
        return self.T[topics.COMPRESSED_IMAGE](
            header=header, format=image_format, data=np.frombuffer(data, np.uint8)
        )

    def camera_info(self, header, intrinsics: Intrinsics, binning: int = 1):
        T = self.T
        f = camera_info_fields(intrinsics, binning=binning)
        return T[topics.CAMERA_INFO](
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

    def joint_state(
        self,
        stamp: int,
        positions: Mapping[str, float],
        velocities: Mapping[str, float] | None = None,
    ):
        """Joint positions by name (rad, or mm for ``*_mm``), optionally velocities (/s)."""
        names = list(positions)
        vel = [] if velocities is None else [float(velocities[n]) for n in names]
        pos = [float(positions[n]) for n in names]
        if not all(map(math.isfinite, pos + vel)):
            raise ValueError(f"joint values must be finite, got {dict(positions)}")
        return self.T[topics.JOINT_STATE](
            header=self.header(stamp, ""),
            name=names,
            position=np.array(pos, np.float64),
            velocity=np.array(vel, np.float64),
            effort=np.array([], np.float64),
        )

    def _pose(self, M: np.ndarray, what: str):
        T = self.T
        M = np.asarray(M, dtype=float)
        if M.shape != (4, 4) or not np.all(np.isfinite(M)):
            raise ValueError(f"{what}: T must be a finite 4x4 matrix")
        x, y, z, w = quaternion_xyzw(M[:3, :3])
        return (float(M[0, 3]), float(M[1, 3]), float(M[2, 3])), T["geometry_msgs/msg/Quaternion"](
            x=x, y=y, z=z, w=w
        )

    def tf_message(self, stamp: int, transforms: Sequence[tuple[str, str, np.ndarray]]):
        """(parent, child, T_parent_child) transforms in one TFMessage."""
        T = self.T
        out = []
        for parent, child, M in transforms:
            (x, y, z), q = self._pose(M, f"{parent}->{child}")
            out.append(
                T["geometry_msgs/msg/TransformStamped"](
                    header=self.header(stamp, parent),
                    child_frame_id=child,
                    transform=T["geometry_msgs/msg/Transform"](
                        translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z), rotation=q
                    ),
                )
            )
        return T[topics.TF_MESSAGE](out)

    def pose_stamped(self, stamp: int, frame_id: str, T_frame_body: np.ndarray):
        """A body's pose (`T_frame_body`, 4x4) in `frame_id`."""
        T = self.T
        (x, y, z), q = self._pose(T_frame_body, frame_id)
        return T[topics.POSE_STAMPED](
            header=self.header(stamp, frame_id),
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z), orientation=q
            ),
        )

    def _color(self, rgba: Sequence[float]):
        r, g, b, a = (float(v) for v in rgba)
        return self.T["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=a)

    def image_marker(
        self,
        header,
        ns: str,
        marker_id: int,
        center_px: tuple[float, float],
        radius_px: float,
        rgba: Sequence[float],
    ):
        """A circle of `radius_px` around `center_px` (OpenCV pixels) in an image."""
        T = self.T
        u, v = (float(c) for c in center_px)
        if not (math.isfinite(u) and math.isfinite(v)):
            raise ValueError(f"a marker needs a finite pixel, got {center_px}")
        return T[topics.IMAGE_MARKER](
            header=header,
            ns=ns,
            id=int(marker_id),
            type=T[topics.IMAGE_MARKER].CIRCLE,
            action=T[topics.IMAGE_MARKER].ADD,
            position=T["geometry_msgs/msg/Point"](x=u, y=v, z=0.0),
            scale=float(radius_px),
            outline_color=self._color(rgba),
            filled=0,
            fill_color=self._color((0, 0, 0, 0)),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            points=[],
            outline_colors=[],
        )

    def sphere_marker(
        self,
        header,
        ns: str,
        marker_id: int,
        position_m: Sequence[float],
        diameter_m: float,
        rgba: Sequence[float],
    ):
        """A sphere of `diameter_m` at `position_m` (m) in the header's frame."""
        T = self.T
        x, y, z = (float(c) for c in position_m)
        if not all(map(math.isfinite, (x, y, z))):
            raise ValueError(f"a marker needs a finite position, got {position_m}")
        d = float(diameter_m)
        return T[topics.MARKER](
            header=header,
            ns=ns,
            id=int(marker_id),
            type=T[topics.MARKER].SPHERE,
            action=T[topics.MARKER].ADD,
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            scale=T["geometry_msgs/msg/Vector3"](x=d, y=d, z=d),
            color=self._color(rgba),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=False,
            points=[],
            colors=[],
            texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](
                header=self.header(0, ""), format="", data=np.zeros(0, np.uint8)
            ),
            uv_coordinates=[],
            text="",
            mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
            mesh_use_embedded_materials=False,
        )

    def string(self, text: str):
        return self.T[topics.STRING](data=str(text))
