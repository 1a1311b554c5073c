"""A dataset camera's calibration in the ROS camera_info YAML layout: the recorder's one
writer (`hw.recording.camera_info.camera_info_yaml`, binning 1: the intrinsics are those
of the image as delivered). The dataset writes two per camera (docs/formats/
dataset-outputs.md): the robot's calibration (the reported K, what a ROS user gets) and
the true K the image was rendered with.

The layout is written by hand there rather than by PyYAML: camera_calibration_parsers'
files put each matrix's data on one flow-style line with rows and cols beside it, which
is what ROS tools and users diff against, and PyYAML's dump has no such per-key style.
"""

from __future__ import annotations

from hw.optics import Intrinsics


def camera_info_yaml(intr: Intrinsics, camera_name: str) -> str:
    """The camera_info YAML text of `intr` (OpenCV pixel convention, as ROS uses)."""
    from hw.recording.camera_info import camera_info_yaml as recorder_yaml

    return recorder_yaml(intr, camera_name=camera_name)
