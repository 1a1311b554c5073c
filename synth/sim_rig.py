"""The simulated rig: the Rig interface over a compiled scene, a renderer and a sensor.

Time is simulated and deterministic: `wait` and `capture` advance the clock; nothing reads
the wall clock. Cameras expose at the readout mode's frame rate (30 fps at 320x240 and
640x480): `capture` waits for the next exposure tick, and every frame carries the joint
state (focal length included) at the start of its exposure. The same seed gives the same
scene, noise and vibration.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hw.interface import (
    Frame,
    FrameTruth,
    JointState,
    Rig,
    RigState,
    TruthRequest,
)
from hw.kinematics import RigKinematics
from hw.optics import intrinsics_for
from hw.spec import SIDES, RigSpec
from hw.transforms import make_T
from synth.actuators import JointSet
from synth.backend import Backend, RenderView, make_backend
from synth.body import Body
from synth.compiled import CompiledScene
from synth.scene import compile_scene, load_scene
from synth.sensor import SensorModel
from synth.truth import target_truth

#: default vibration amplitude (rad rms scale) on sand; rigid floors do not shake
SAND_VIBRATION_RAD = math.radians(0.35)


class SimRig(Rig):
    """A simulated dual-PTZ rig on a wheeled base in a scene.

    scene: a built-in scene name or a scene file path; resolution: a readout mode of the
    spec's sensor ("320x240"); backend: "pyrender" or "blender"; start_pose: (x m, y m,
    yaw rad) of the body; joints: the initial joint state (rad, mm); sensor_noise: apply
    shot/read noise (quantisation always); vibration_rad: shake amplitude (None: the
    scene's ground decides).
    """

    def __init__(
        self,
        scene: str | Path = "sand",
        resolution: str = "320x240",
        seed: int = 0,
        backend: str = "pyrender",
        spec: RigSpec | None = None,
        start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        joints: JointState | None = None,
        sensor_noise: bool = True,
        vibration_rad: float | None = None,
        backend_options: dict | None = None,
        compiled: CompiledScene | None = None,
    ):
        self.spec = spec or RigSpec()
        if any(self.spec.sensor.distortion):
            raise ValueError(
                "the simulator renders no lens distortion; give a rig spec whose "
                "sensor.distortion is all zeros"
            )
        self.mode = self.spec.sensor.mode(resolution)
        self.resolution = resolution
        self.seed = seed
        self.scene = compiled or compile_scene(load_scene(scene), seed)
        self.kinematics = RigKinematics(self.spec)
        self.joints = JointSet(self.spec, joints)
        if vibration_rad is None:
            vibration_rad = SAND_VIBRATION_RAD if self.scene.ground == "sand" else 0.0
        self.body = Body(self.spec, self.scene.terrain, seed, start_pose, vibration_rad)
        self.sensor = SensorModel(self.spec.sensor, self.mode.binning, seed, noise=sensor_noise)
        self._rng = np.random.default_rng([seed, 11])
        self._backend_name = backend
        self._backend_options = backend_options or {}
        self._backend: Backend | None = None
        self._clock_s = 0.0
        self._next_tick = 0
        self._target_fn: Callable[[float], tuple[float, float, float]] | None = None
        self._target_pos = np.asarray(self.scene.target.position_world_m, float)
        self._illumination = 1.0

    # --- the Rig interface ---------------------------------------------------------------

    def now_s(self) -> float:
        return self._clock_s

    def command(self, targets: dict[str, float], speeds: dict[str, float] | None = None) -> None:
        self.joints.command(self._clock_s, targets, speeds)

    def state(self) -> RigState:
        return self.joints.state(self._clock_s)

    def drive(self, forward_m_s: float, yaw_rate_rad_s: float) -> None:
        self.body.set_velocity(forward_m_s, yaw_rate_rad_s)

    def pose(self) -> np.ndarray:
        return self.body.pose_estimate()

    def wait(self, duration_s: float) -> None:
        if not duration_s >= 0:
            raise ValueError(f"wait duration must be >= 0 s, got {duration_s}")
        self._advance_to(self._clock_s + duration_s)

    def capture(
        self, cameras: tuple[str, ...] = SIDES, truth: TruthRequest | None = None
    ) -> dict[str, Frame]:
        for c in cameras:
            if c not in SIDES:
                raise ValueError(f"camera must be one of {SIDES}, got {c!r}")
        truth = truth or TruthRequest()
        period = 1.0 / self.mode.fps
        tick = max(self._next_tick, math.ceil(self._clock_s / period - 1e-9))
        t_exp = tick * period
        self._next_tick = tick + 1
        self._advance_to(t_exp)
        joints = self.joints.positions(t_exp)
        T_world_robot = self.body.pose_true(t_exp)
        T_est = self.body.pose_estimate()
        target = self.target_position(t_exp)
        T_world_target = make_T(t=target)
        backend = self.backend
        frames = {}
        for side in cameras:
            intr = intrinsics_for(self.spec, joints.focal_mm(side), self.resolution)
            T_robot_cam = self.kinematics.T_robot_cam(joints, side)
            T_world_cam = T_world_robot @ T_robot_cam
            out = backend.render(
                RenderView(T_world_cam, intr, T_world_target, truth.depth, truth.mask)
            )
            radiance = (
                out.radiance
                if self._illumination == 1.0
                else (out.radiance * np.float32(self._illumination))
            )
            image = self.sensor.apply(radiance, self._rng)
            ft = None
            if truth.target or truth.mask or truth.depth:
                ft = FrameTruth(
                    T_world_robot=T_world_robot,
                    T_world_cam=T_world_cam,
                    target=target_truth(
                        self.scene, target, T_world_robot, T_world_cam, intr, out.mask
                    ),
                    target_position_world_m=tuple(float(v) for v in target),
                    mask=out.mask,
                    depth_m=out.depth_m,
                )
            frames[side] = Frame(
                image=image,
                camera=side,
                stamp_s=t_exp,
                joints=joints,
                intrinsics=intr,
                T_robot_cam=T_robot_cam,
                T_world_robot=T_est,
                truth=ft,
            )
        return frames

    def close(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None

    # --- simulator-only controls -----------------------------------------------------------

    @property
    def backend(self) -> Backend:
        if self._backend is None:
            self._backend = make_backend(self._backend_name, self.scene, **self._backend_options)
        return self._backend

    def set_target(self, position_world_m: tuple[float, float, float]) -> None:
        """Put the target's centre at a fixed world position (m)."""
        p = np.asarray(position_world_m, float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"target position must be 3 finite numbers, got {position_world_m}")
        self._target_fn = None
        self._target_pos = p

    def set_illumination(self, scale: float) -> None:
        """Scale all of the scene's light (sun and sky) by `scale` from the next capture on:
        a cloud over the sun, a dimmer indoors. The exposure stays fixed, as on the robot."""
        if not (math.isfinite(scale) and scale >= 0):
            raise ValueError(f"illumination scale must be a finite number >= 0, got {scale}")
        self._illumination = float(scale)

    def set_target_trajectory(self, fn: Callable[[float], tuple[float, float, float]]) -> None:
        """Move the target along `fn(t_s) -> (x, y, z)` world metres (rig time)."""
        self._target_fn = fn

    def target_position(self, t_s: float | None = None) -> np.ndarray:
        t = self._clock_s if t_s is None else t_s
        if self._target_fn is not None:
            return np.asarray(self._target_fn(t), float)
        return self._target_pos

    def true_pose(self) -> np.ndarray:
        """T_world_robot now with vibration (ground truth; control must use `pose()`)."""
        return self.body.pose_true(self._clock_s)

    def _advance_to(self, t_s: float) -> None:
        if t_s < self._clock_s:
            return
        self.body.advance_to(t_s)
        self._clock_s = t_s
