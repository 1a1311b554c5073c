"""Topic names, frame ids and ROS 2 message types of the rig's recordings (MCAP,
hw.recording.mcap_writer) and of its live view (hw.recording.live): one place, so a
recording and the live view show in Foxglove the same way.

Frames: ``world`` (the rig's odometry world, REP-103) -> ``base_link`` (the robot, its pose
estimate) -> ``neck`` -> ``<side>_head`` (fixed mount) -> ``<side>_camera_optical``
(OpenCV optical axes; the frame_id of that camera's images).

=============================== =============================== ===========================
topic                           type                            frame_id
=============================== =============================== ===========================
``/<camera>/image/compressed``  sensor_msgs/msg/CompressedImage ``<camera>_camera_optical``
``/<camera>/camera_info``       sensor_msgs/msg/CameraInfo      ``<camera>_camera_optical``
``/joint_states``               sensor_msgs/msg/JointState      (none)
``/tf``, ``/tf_static``         tf2_msgs/msg/TFMessage          parent -> child frames
live view only:
``/pose_estimate``              geometry_msgs/msg/PoseStamped   ``world``
``/<camera>/detections``        visualization_msgs/msg/         ``<camera>_camera_optical``
                                ImageMarker
``/mission/target``             visualization_msgs/msg/Marker   ``world`` (tracked) or
                                                                ``base_link`` (detected)
``/mission/phase``              std_msgs/msg/String             (no header)
=============================== =============================== ===========================
"""

from __future__ import annotations

WORLD, BASE, NECK = "world", "base_link", "neck"

JOINT_STATES = "/joint_states"
TF = "/tf"
TF_STATIC = "/tf_static"
POSE_ESTIMATE = "/pose_estimate"
MISSION_PHASE = "/mission/phase"
MISSION_TARGET = "/mission/target"

COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
IMAGE_MARKER = "visualization_msgs/msg/ImageMarker"
MARKER = "visualization_msgs/msg/Marker"
STRING = "std_msgs/msg/String"


def optical_frame_id(camera: str) -> str:
    return f"{camera}_camera_optical"


def head_frame_id(side: str) -> str:
    return f"{side}_head"


def image_topic(camera: str) -> str:
    return f"/{camera}/image/compressed"


def camera_info_topic(camera: str) -> str:
    return f"/{camera}/camera_info"


def detections_topic(camera: str) -> str:
    return f"/{camera}/detections"


def live_topics(cameras: tuple[str, ...]) -> dict[str, str]:
    """Every topic of the live view for `cameras`, with its message type."""
    out: dict[str, str] = {}
    for c in cameras:
        out[image_topic(c)] = COMPRESSED_IMAGE
        out[camera_info_topic(c)] = CAMERA_INFO
        out[detections_topic(c)] = IMAGE_MARKER
    out.update(
        {
            JOINT_STATES: JOINT_STATE,
            TF: TF_MESSAGE,
            TF_STATIC: TF_MESSAGE,
            POSE_ESTIMATE: POSE_STAMPED,
            MISSION_TARGET: MARKER,
            MISSION_PHASE: STRING,
        }
    )
    return out
