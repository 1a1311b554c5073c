"""The sensor model applied after any backend: exposure, noise, ADC, sRGB and JPEG.

Input is linear radiance (1.0 = a white Lambertian surface under the full sun), output the
8-bit sRGB-encoded RGB image a camera driver would deliver. Per output pixel the model
averages `n` native pixels (the readout mode's b x b binning: n = b^2 by default, fewer
where `pixels_averaged` caps it) and works in the electrons of their sum:

- signal: `exposure` of the clip level (the smaller of the full well and the ADC's range
  at the conversion gain) for a radiance of 1.0, times a fixed per-pixel gain pattern
  (PRNU, `prnu_fraction` rms per native pixel, so /sqrt(n) per output pixel);
- temporal noise: shot noise (variance = signal), read noise (each native pixel read
  once: n * read_noise_e^2) and the shot noise of the dark charge (n * dark current *
  exposure time; its mean is removed by the black-level clamp, as cameras do);
- ADC: the sum divided by n * e_per_dn (the average in native DN), rounded, clipped at
  2^adc_bits - 1; then the sRGB curve to 8 bits, then optionally a JPEG round trip
  (OpenCV's libjpeg, 4:2:0 chroma) at `jpeg_quality`.

Photon transfer of the raw DN (`raw`): var = mean / (n K) + read_noise_e^2 / (n K^2) +
1/12, with K = e_per_dn / analog_gain the native electrons per DN.

The defaults are the rig spec's sensor as the simulator always had it (`ideal`): a 6000 e-
native well, 4 e- read noise, a 10-bit ADC spanning the well, the full b x b average, no
dark charge, PRNU or JPEG; at 320x240 (4x4) the output well is 96000 e-, so a flat field
at 0.85 of it has an SNR of 286 (at 0.17: 128).

`PTZ_CMOS_1_3IN_30FPS` holds what a real PTZ camera stream has instead (kinds of source:
datasheets of 1/3" 1.2-1.3 MP CMOS sensors with 3.0-3.75 um pixels and their EMVA 1288
reports; values are typical of the class, not one part's):

- full well 6000 e- for a 3.2 um front-side-illuminated 4T pixel (such parts quote
  5000-12000 e-, about 500-900 e- per um^2); read noise 4 e- rms at unity gain (2-7 e-);
- a 12-bit ADC spanning the well: 1.47 e-/DN (conversion gain, at the pixel 40-100 uV/e-);
- dark current 25 e-/s at a 45-60 C junction (the class quotes 5-50 e-/s, doubling every
  6-7 C): at 30 fps (33 ms at most) under 1 e-, below the read noise;
- PRNU 1 % rms (0.5-1.5 %);
- binning's effect: averaging n pixels raises the shot-limited SNR by sqrt(n). A native
  pixel reaches sqrt(6000) = 77 (37.8 dB) at the full well; today's 4x4 average 310. An IP
  camera's low-resolution stream comes from its ISP's scaler, whose few-tap (bilinear)
  filter averages about 4 native pixels whatever the factor: `pixels_averaged` = 4, so the
  320x240 stream's SNR is 2x, not 4x, the native pixel's;
- JPEG quality 85 (IP cameras' "high" setting; their defaults sit at 70-90).

Noise comes from a seeded bank of 4M standard normals drawn once; each frame takes a window
at an offset drawn from the frame's generator. Frames are then deterministic for a seed
and cost well under a millisecond at 320x240, where drawing fresh normals costs ~3 ms.
The price: two frames whose windows overlap share that stretch of the noise, shifted (at
320x240 a window is 5 % of the bank). Each pixel's noise is still independent of its
neighbours', which is what per-frame perception sees; an algorithm that correlates the
noise across frames should construct the model with a larger bank in mind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from hw.spec import SensorSpec

_BANK_SIZE = 1 << 22

#: SensorModel keyword arguments of a 1/3" CMOS PTZ camera streaming JPEG at 30 fps
#: (module docstring: where each number comes from)
PTZ_CMOS_1_3IN_30FPS: dict[str, float | int] = {
    "full_well_e": 6000.0,
    "read_noise_e": 4.0,
    "adc_bits": 12,
    "dark_current_e_per_s": 25.0,
    "exposure_time_s": 1.0 / 30.0,
    "prnu_fraction": 0.01,
    "pixels_averaged": 4,
    "jpeg_quality": 85,
}


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear [0, 1] -> sRGB-encoded [0, 1] (IEC 61966-2-1)."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded [0, 1] -> linear [0, 1]."""
    x = np.clip(encoded, 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


def jpeg_round_trip(rgb: np.ndarray, quality: int) -> np.ndarray:
    """HxWx3 uint8 RGB through OpenCV's JPEG encoder at `quality` (1-100) and back."""
    ok, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    )
    if not ok:
        raise RuntimeError(f"JPEG encoding at quality {quality} failed")
    return cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


@dataclass
class SensorModel:
    """Turns radiance into 8-bit images for one sensor and readout binning.

    `exposure` is the fraction of the clip level a radiance of 1.0 fills (a fixed exposure:
    no auto-exposure, so brightness is comparable across frames). The keyword arguments
    below override the rig spec's sensor (None: the spec's value); units are in the names:

    - `full_well_e`: electrons at saturation of one native pixel;
    - `read_noise_e`: rms electrons of one native pixel's read;
    - `adc_bits`: ADC resolution (1-16);
    - `e_per_dn`: native electrons per DN at unity analog gain (None: the ADC spans the
      well, full_well_e / (2^adc_bits - 1));
    - `analog_gain`: >= 1 amplifies before the ADC: fewer electrons reach the same DN;
    - `dark_current_e_per_s`, `exposure_time_s`: dark charge per native pixel;
    - `prnu_fraction`: rms pixel-to-pixel gain spread of native pixels (fixed per seed);
    - `pixels_averaged`: native pixels averaged per output pixel, at most b^2 (None: b^2);
    - `jpeg_quality`: 1-100 for a JPEG round trip of the output, 0 or None for none.
    """

    sensor: SensorSpec
    binning: int
    seed: int
    exposure: float = 0.85
    noise: bool = True
    full_well_e: float | None = None
    read_noise_e: float | None = None
    adc_bits: int | None = None
    e_per_dn: float | None = None
    analog_gain: float = 1.0
    dark_current_e_per_s: float = 0.0
    exposure_time_s: float = 1.0 / 30.0
    prnu_fraction: float = 0.0
    pixels_averaged: int | None = None
    jpeg_quality: int | None = None

    def __post_init__(self) -> None:
        self._check()
        fw = float(self.sensor.full_well_e if self.full_well_e is None else self.full_well_e)
        rn = float(self.sensor.read_noise_e if self.read_noise_e is None else self.read_noise_e)
        bits = int(self.sensor.adc_bits if self.adc_bits is None else self.adc_bits)
        self.levels = (1 << bits) - 1
        b2 = self.binning**2
        self.n_averaged = b2 if self.pixels_averaged is None else min(self.pixels_averaged, b2)
        n = self.n_averaged
        k0 = fw / self.levels if self.e_per_dn is None else float(self.e_per_dn)
        #: native electrons per DN (the analog gain applied)
        self.gain_e_per_dn = k0 / self.analog_gain
        clip_native = min(fw, self.levels * self.gain_e_per_dn)
        #: electrons of an output pixel (the sum of its n native pixels) at the clip level
        self.full_well_e_out = n * clip_native
        self.read_noise_e_out = rn * math.sqrt(n)
        self.dark_e_native = self.dark_current_e_per_s * self.exposure_time_s
        self._well_clips = fw < self.levels * self.gain_e_per_dn * (1 - 1e-9)
        self._well_sum = np.float32(n * fw)
        codes = np.arange(self.levels + 1, dtype=np.float64) / self.levels
        self._lut = np.round(srgb_encode(codes) * 255.0).astype(np.uint8)
        bank_rng = np.random.default_rng([self.seed, 7])
        self._bank = bank_rng.standard_normal(_BANK_SIZE, dtype=np.float32)
        self._scale = np.float32(self.exposure * self.full_well_e_out)
        self._to_code = np.float32(1.0 / (n * self.gain_e_per_dn))
        self._read_var = np.float32(n * (rn**2 + self.dark_e_native))
        #: electrons per unit radiance by output shape: the gain pattern times `_scale`
        self._gain: dict[tuple[int, ...], np.ndarray] = {}

    def _check(self) -> None:
        def bad(name, value, need):
            return ValueError(f"SensorModel {name}={value!r}: {need}")

        if not (isinstance(self.binning, int) and self.binning >= 1):
            raise bad("binning", self.binning, "need an integer >= 1")
        for name in ("full_well_e", "e_per_dn"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise bad(name, v, "need a finite number > 0 (or None for the spec's)")
        for name in ("read_noise_e", "dark_current_e_per_s", "exposure_time_s", "prnu_fraction"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise bad(name, v, "need a finite number >= 0")
        if not (math.isfinite(self.analog_gain) and self.analog_gain > 0):
            raise bad("analog_gain", self.analog_gain, "need a finite number > 0")
        if not (math.isfinite(self.exposure) and self.exposure > 0):
            raise bad("exposure", self.exposure, "need a finite number > 0")
        if self.adc_bits is not None and not 1 <= self.adc_bits <= 16:
            raise bad("adc_bits", self.adc_bits, "need 1..16")
        if self.pixels_averaged is not None and not (
            isinstance(self.pixels_averaged, int) and self.pixels_averaged >= 1
        ):
            raise bad("pixels_averaged", self.pixels_averaged, "need an integer >= 1 (or None)")
        q = self.jpeg_quality
        if q is not None and q != 0 and not (isinstance(q, int) and 1 <= q <= 100):
            raise bad("jpeg_quality", q, "need an integer 1..100, or 0/None for no JPEG")

    def _prnu_map(self, shape: tuple[int, ...]) -> np.ndarray:
        """The unit's fixed gain pattern for an output of `shape` (seeded)."""
        rng = np.random.default_rng([self.seed, 13, *shape])
        sd = self.prnu_fraction / math.sqrt(self.n_averaged)
        return (1.0 + sd * rng.standard_normal(shape)).astype(np.float32)

    def _gain_map(self, shape: tuple[int, ...]) -> np.ndarray:
        """Electrons per unit radiance of each output value of `shape`: the gain pattern
        times the exposure's scale (cached), so a frame pays one multiplication for both."""
        m = self._gain.get(shape)
        if m is None:
            m = self._gain[shape] = self._prnu_map(shape) * self._scale
        return m

    def raw(self, radiance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """HxWx3 float linear radiance -> HxWx3 uint16 DN (the average of the n native
        pixels in native DN, black level removed), before sRGB and JPEG. Draws from `rng`."""
        radiance = np.asarray(radiance, dtype=np.float32)
        if self.noise and self.prnu_fraction > 0:
            e = radiance * self._gain_map(radiance.shape)
        else:
            e = radiance * self._scale
        if self.noise:
            n = e.size
            off = int(rng.integers(0, _BANK_SIZE - n)) if n < _BANK_SIZE else 0
            z = (
                self._bank[off : off + n].reshape(e.shape)
                if n < _BANK_SIZE
                else (rng.standard_normal(e.shape, dtype=np.float32))
            )
            _max_scalar(e, 0.0)
            # e += sqrt(e + read_var) * z, in place (the same float32 operations)
            shot = e + self._read_var
            np.sqrt(shot, out=shot)
            shot *= z
            e += shot
        if self._well_clips:
            _min_scalar(e, self._well_sum)
        # clip(e * to_code + 0.5, 0, levels), in place
        e *= self._to_code
        e += np.float32(0.5)
        _max_scalar(e, 0.0)
        _min_scalar(e, self.levels)
        return e.astype(np.uint16)

    def apply(self, radiance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """HxWx3 float linear radiance -> HxWx3 uint8 sRGB image. Draws from `rng`."""
        img = np.take(self._lut, self.raw(radiance, rng))  # ~2x faster than indexing
        if self.jpeg_quality:
            img = jpeg_round_trip(img, self.jpeg_quality)
        return img


def _flat2d(a: np.ndarray) -> np.ndarray:
    """A C-contiguous float32 array as one 2-D OpenCV single-channel matrix (a view)."""
    return a.reshape(a.shape[0], -1)


def _max_scalar(a: np.ndarray, v: float) -> None:
    """a = max(a, v) in place (float32, no NaN): OpenCV's, ~3x numpy 1.26's np.maximum
    against a scalar, with the same values (max is exact)."""
    f = _flat2d(a)
    cv2.max(f, float(v), dst=f)


def _min_scalar(a: np.ndarray, v: float) -> None:
    """a = min(a, v) in place, as `_max_scalar`."""
    f = _flat2d(a)
    cv2.min(f, float(v), dst=f)


_SHARED: dict = {}


def shared_sensor_model(sensor, binning: int, bank_seed: int, **options) -> SensorModel:
    """One SensorModel per (sensor spec, binning, bank seed, options) in this process: its
    bank of normals costs ~70 ms to draw, several stereo renders' worth, so rigs built one
    after another (a dataset worker's samples) share it. Each frame's window into the bank
    comes from the rig's own generator, so what a rig renders still depends on its seed."""
    key = (id(sensor), binning, bank_seed, tuple(sorted(options.items())))
    if key not in _SHARED:
        _SHARED.clear()  # one model at a time: a worker renders one kind of rig
        _SHARED[key] = (sensor, SensorModel(sensor, binning, bank_seed, **options))
    return _SHARED[key][1]
