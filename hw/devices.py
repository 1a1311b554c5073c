"""Small device interfaces the hardware rig composes: a pan-tilt head (with its zoom) and
a wheeled base. Drivers in hw.drivers implement them; the rig maps their readings to
its joints (hw.interface.JOINTS).

Angles are radians with the paper's signs (pan right +, tilt up +), speeds rad/s, focal
lengths mm, stamps seconds on the driver's clock (time.monotonic by default, the
hardware rig's clock).
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class AxisReading:
    """One axis as the device reported it. `stamp_s`: when the device sampled it, as the
    driver estimates it (serial: when the query's last byte reached the device; UDP: the
    middle of the exchange); `round_trip_s`: that exchange's duration, a bound on the
    stamp's error."""

    head: str
    axis: str  # "pan", "tilt" (rad) or "focal" (mm)
    stamp_s: float
    value: float
    round_trip_s: float


@dataclass(frozen=True)
class HeadReading:
    """One poll of a head: pan, tilt and, where the head has a zoom, focal length."""

    head: str
    samples: tuple[AxisReading, ...]

    def value(self, axis: str) -> float:
        for s in self.samples:
            if s.axis == axis:
                return s.value
        raise KeyError(f"{self.head} reading has no {axis!r} axis")

    @property
    def pan_rad(self) -> float:
        return self.value("pan")

    @property
    def tilt_rad(self) -> float:
        return self.value("tilt")

    @property
    def focal_mm(self) -> float | None:
        try:
            return self.value("focal")
        except KeyError:
            return None

    @property
    def stamp_s(self) -> float:
        return max(s.stamp_s for s in self.samples)


@dataclass
class DeviceCounters:
    """What went wrong talking to one device, for health reports."""

    garbled: int = 0  # replies rejected: framing, checksum, short
    timeouts: int = 0  # tries that got no reply in time
    retries: int = 0
    rejected: int = 0  # commands the device refused
    stale: int = 0  # replies to an earlier request, discarded
    last_ok_s: float | None = None
    last_error: str = ""

    @property
    def errors(self) -> int:
        return self.garbled + self.timeouts + self.rejected


class PanTiltHead(ABC):
    """A pan-tilt head with a zoom lens, addressed by its `name` ("left_head")."""

    name: str
    counters: DeviceCounters

    @abstractmethod
    def command_position(
        self, pan_rad: float, tilt_rad: float, speed_rad_s: float | None = None
    ) -> None:
        """Move to an absolute position; `speed_rad_s` caps both axes: honoured, or refused
        as `check_speed_cap` refuses it (Pelco's absolute commands carry no speed)."""

    @abstractmethod
    def check_speed_cap(self, speed_rad_s: float) -> None:
        """Raise CommandRejected naming this head if an absolute move capped at
        `speed_rad_s` (rad/s) cannot be honoured (hw.drivers.speed_cap); the rig asks
        before anything moves."""

    @abstractmethod
    def command_velocity(self, pan_rad_s: float, tilt_rad_s: float) -> None:
        """Move continuously; 0, 0 stops."""

    @abstractmethod
    def command_focal(self, focal_mm: float) -> None:
        """Zoom to a focal length (through the calibration's zoom table)."""

    @abstractmethod
    def command_zoom_velocity(self, direction: int) -> None:
        """Zoom continuously: +1 tele, -1 wide, 0 stop."""

    @abstractmethod
    def read_position(self) -> HeadReading:
        """Query the device now: stamped pan, tilt and focal length."""

    def stop(self) -> None:
        self.command_velocity(0.0, 0.0)
        self.command_zoom_velocity(0)

    def close(self) -> None:  # noqa: B027 - optional
        pass


@dataclass(frozen=True)
class OdometryReading:
    """Wheel odometry: cumulative wheel travel (m) and the integrated planar pose of the
    base (x forward, y left, yaw left +, from where the driver started)."""

    stamp_s: float
    left_m: float
    right_m: float
    x_m: float
    y_m: float
    yaw_rad: float


class Base(ABC):
    """A differential-drive base. The watchdog stops it when `drive()` is not called
    again within `watchdog_s`."""

    name: str
    watchdog_s: float
    counters: DeviceCounters

    @abstractmethod
    def drive(self, forward_m_s: float, yaw_rate_rad_s: float) -> None: ...

    @abstractmethod
    def stop(self) -> None: ...

    @abstractmethod
    def read_odometry(self) -> OdometryReading: ...

    def close(self) -> None:  # noqa: B027 - optional
        pass


class HeadPoller:
    """Polls heads at `rate_hz` (each head once a cycle) on a thread and hands every
    reading to `on_reading`; a head that fails is recorded in `errors` and polled again
    next cycle (its driver's counters say how it failed)."""

    def __init__(
        self,
        heads: list[PanTiltHead],
        on_reading: Callable[[HeadReading], None],
        rate_hz: float = 5.0,
    ):
        if not rate_hz > 0:
            raise ValueError(f"poll rate must be > 0 Hz, got {rate_hz}")
        self.heads = heads
        self.on_reading = on_reading
        self.period_s = 1.0 / rate_hz
        self.errors: dict[str, Exception] = {}
        self.cycles = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="head-poller", daemon=True)

    def start(self) -> HeadPoller:
        self._thread.start()
        return self

    def _run(self) -> None:
        import time

        next_t = time.monotonic()
        while not self._stop.is_set():
            for head in self.heads:
                try:
                    reading = head.read_position()
                except Exception as exc:  # a failing head must not stop the others' polls
                    self.errors[head.name] = exc
                    continue
                self.errors.pop(head.name, None)
                self.on_reading(reading)
            self.cycles += 1
            next_t += self.period_s
            delay = next_t - time.monotonic()
            if delay < 0:  # the bus is slower than the rate: run flat out, do not pile up
                next_t = time.monotonic()
                delay = 0.0
            self._stop.wait(delay)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
