"""The sensor model applied after any backend: exposure, shot and read noise, ADC, sRGB.

Input is linear radiance (1.0 = a white Lambertian surface under the full sun), output the
8-bit sRGB-encoded RGB image a camera driver would deliver. The model works in electrons
of one *binned* output pixel: binning b x b sums b^2 native pixels, so the full well grows
by b^2 and the read noise (digital binning, b^2 reads) by b.

Noise comes from a seeded bank of 4M standard normals drawn once; each frame takes a window
at an offset drawn from the frame's generator. Frames are then deterministic for a seed
and cost well under a millisecond at 320x240, where drawing fresh normals costs ~3 ms.
The price: two frames whose windows overlap share that stretch of the noise, shifted (at
320x240 a window is 5 % of the bank). Each pixel's noise is still independent of its
neighbours', which is what per-frame perception sees; an algorithm that correlates the
noise across frames should construct the model with a larger bank in mind.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hw.spec import SensorSpec

_BANK_SIZE = 1 << 22


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear [0, 1] -> sRGB-encoded [0, 1] (IEC 61966-2-1)."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded [0, 1] -> linear [0, 1]."""
    x = np.clip(encoded, 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


@dataclass
class SensorModel:
    """Turns radiance into 8-bit images for one sensor and readout binning.

    `exposure` is the fraction of the full well a radiance of 1.0 fills (a fixed exposure:
    no auto-exposure, so brightness is comparable across frames).
    """

    sensor: SensorSpec
    binning: int
    seed: int
    exposure: float = 0.85
    noise: bool = True

    def __post_init__(self) -> None:
        self.full_well_e = self.sensor.full_well_e * self.binning**2
        self.read_noise_e = self.sensor.read_noise_e * self.binning
        self.levels = (1 << self.sensor.adc_bits) - 1
        codes = np.arange(self.levels + 1, dtype=np.float64) / self.levels
        self._lut = np.round(srgb_encode(codes) * 255.0).astype(np.uint8)
        bank_rng = np.random.default_rng([self.seed, 7])
        self._bank = bank_rng.standard_normal(_BANK_SIZE, dtype=np.float32)
        self._scale = np.float32(self.exposure * self.full_well_e)
        self._to_code = np.float32(self.levels / self.full_well_e)
        self._read_var = np.float32(self.read_noise_e**2)

    def apply(self, radiance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """HxWx3 float linear radiance -> HxWx3 uint8 sRGB image. Draws from `rng`."""
        e = np.asarray(radiance, dtype=np.float32) * self._scale
        if self.noise:
            n = e.size
            off = int(rng.integers(0, _BANK_SIZE - n)) if n < _BANK_SIZE else 0
            z = (
                self._bank[off : off + n].reshape(e.shape)
                if n < _BANK_SIZE
                else (rng.standard_normal(e.shape, dtype=np.float32))
            )
            np.maximum(e, 0, out=e)
            e += np.sqrt(e + self._read_var) * z
        code = np.clip(e * self._to_code + 0.5, 0, self.levels).astype(np.uint16)
        return self._lut[code]
