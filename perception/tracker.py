"""Colour particle filter for tracking the target in one camera's image.

After Nummiaro, Koller-Meier and Van Gool (2003), "An adaptive color-based particle
filter", which the paper's tracking stage follows:

- state per particle: position (u, v) px, velocity (du, dv) px/frame and log window
  scale; constant-velocity motion with Gaussian diffusion;
- observation: the colour histogram (hue-saturation bins plus a dark bin, as the target
  model uses) of an elliptic window around the particle, each sample weighted by an
  Epanechnikov kernel; likelihood ``exp(-lambda * (1 - rho))`` with ``rho`` the
  Bhattacharyya coefficient against the target's reference histogram (importance
  sampling with the motion model as proposal);
- the estimate is the weighted mean state; the effective sample size
  ``1 / sum(w^2)`` is monitored every frame and the particles are resampled
  systematically (one seeded uniform draw) when it falls below half the particles;
- the reference histogram is updated every `update_period` frames, and only when the
  match at the estimate is good (``rho > update_rho_min``):
  ``q <- (1 - alpha) q + alpha p``. Ungated updates drift onto the background;
- the target is reported lost when the best match stays below `lost_rho` for
  `lost_frames` frames in a row.

Everything is vectorised over particles: each window is sampled on a fixed grid of
`grid` x `grid` points, so one frame costs one histogram of N * grid^2 samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.colour_bins import hue_saturation_bins

H_BINS = 16
S_BINS = 4
V_MIN = 40
N_BINS = H_BINS * S_BINS + 1


def tracker_bins(rgb: np.ndarray) -> np.ndarray:
    """HxW int32 histogram bin of every pixel (hue x saturation, plus one dark bin)."""
    return hue_saturation_bins(rgb, H_BINS, S_BINS, V_MIN)


@dataclass(frozen=True)
class TrackerConfig:
    n_particles: int = 200
    grid: int = 9
    sigma_pos_px: float = 3.0
    sigma_vel_px: float = 1.0
    sigma_log_scale: float = 0.02
    likelihood_lambda: float = 20.0
    ess_resample_fraction: float = 0.5
    update_period: int = 5
    update_alpha: float = 0.1
    update_rho_min: float = 0.8
    lost_rho: float = 0.5
    lost_frames: int = 5


@dataclass(frozen=True)
class TrackState:
    """Estimate of one frame: centre (u, v) px, window half-size (px), match and ESS."""

    center_px: tuple[float, float]
    half_size_px: tuple[float, float]
    rho: float
    ess: float
    resampled: bool
    model_updated: bool
    lost: bool


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices of N systematic resamples of normalised `weights` (one uniform draw)."""
    n = weights.size
    positions = (rng.random() + np.arange(n)) / n
    cum = np.cumsum(weights)
    cum[-1] = 1.0
    return np.searchsorted(cum, positions, side="right").clip(0, n - 1)


class ColourParticleFilter:
    """Track one target from an initial box. Deterministic for a given `seed`."""

    def __init__(
        self,
        rgb: np.ndarray,
        center_px: tuple[float, float],
        half_size_px: tuple[float, float],
        seed: int = 0,
        config: TrackerConfig | None = None,
    ):
        self.cfg = config or TrackerConfig()
        if self.cfg.n_particles < 2:
            raise ValueError(f"n_particles must be >= 2, got {self.cfg.n_particles}")
        if min(half_size_px) < 1:
            raise ValueError(f"half_size_px must be >= 1 px, got {half_size_px}")
        self.rng = np.random.default_rng(seed)
        self.half0 = np.asarray(half_size_px, np.float64)
        g = self.cfg.grid
        t = (np.arange(g) + 0.5) / g * 2.0 - 1.0
        gx, gy = np.meshgrid(t, t)
        r2 = gx**2 + gy**2
        inside = r2 < 1.0
        self._gx, self._gy = gx[inside], gy[inside]
        k = 1.0 - r2[inside]  # Epanechnikov profile
        self._kernel = k / k.sum()
        n = self.cfg.n_particles
        self.particles = np.zeros((n, 5))
        self.particles[:, 0] = center_px[0]
        self.particles[:, 1] = center_px[1]
        self.weights = np.full(n, 1.0 / n)
        self.reference = self._histograms(rgb, self.particles[:1])[0]
        self.frame_index = 0
        self._bad = 0
        self.estimate = np.array([center_px[0], center_px[1], 0.0, 0.0, 0.0])

    def _sample_px(self, states: np.ndarray, shape: tuple[int, int]):
        """Integer sample pixels (rows, cols) of every state's window, clipped to the image."""
        h, w = shape
        scale = np.exp(states[:, 4])[:, None]
        us = states[:, 0:1] + self._gx[None, :] * (self.half0[0] * scale)
        vs = states[:, 1:2] + self._gy[None, :] * (self.half0[1] * scale)
        ui = np.clip(np.rint(us), 0, w - 1).astype(np.intp)
        vi = np.clip(np.rint(vs), 0, h - 1).astype(np.intp)
        return vi, ui

    def _histograms(self, rgb: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Kernel-weighted colour histograms (len(states) x N_BINS) of the windows.

        Only the box that holds every sample is converted to bins."""
        vi, ui = self._sample_px(states, rgb.shape[:2])
        x0, x1, y0, y1 = int(ui.min()), int(ui.max()) + 1, int(vi.min()), int(vi.max()) + 1
        bins = tracker_bins(np.ascontiguousarray(rgb[y0:y1, x0:x1]))
        b = bins[vi - y0, ui - x0]
        flat = (np.arange(len(states))[:, None] * N_BINS + b).ravel()
        wts = np.broadcast_to(self._kernel, b.shape).ravel()
        return np.bincount(flat, wts, len(states) * N_BINS).reshape(len(states), N_BINS)

    def step(self, rgb: np.ndarray) -> TrackState:
        """Predict, weigh by colour match in `rgb`, estimate, resample, maybe update."""
        c = self.cfg
        p = self.particles
        n = len(p)
        noise = self.rng.standard_normal((n, 5))
        p[:, 0] += p[:, 2] + noise[:, 0] * c.sigma_pos_px
        p[:, 1] += p[:, 3] + noise[:, 1] * c.sigma_pos_px
        p[:, 2] += noise[:, 2] * c.sigma_vel_px
        p[:, 3] += noise[:, 3] * c.sigma_vel_px
        p[:, 4] += noise[:, 4] * c.sigma_log_scale
        h, w = rgb.shape[:2]
        np.clip(p[:, 0], 0, w - 1, out=p[:, 0])
        np.clip(p[:, 1], 0, h - 1, out=p[:, 1])
        np.clip(p[:, 4], -1.0, 1.0, out=p[:, 4])
        hist = self._histograms(rgb, p)
        rho = np.sqrt(hist * self.reference[None, :]).sum(1)
        logw = np.log(self.weights + 1e-300) - c.likelihood_lambda * (1.0 - rho)
        logw -= logw.max()
        wts = np.exp(logw)
        wts /= wts.sum()
        self.weights = wts
        self.estimate = wts @ p
        ess = 1.0 / float((wts**2).sum())
        p_est = self._histograms(rgb, self.estimate[None, :])[0]
        rho_est = float(np.sqrt(p_est * self.reference).sum())
        self.frame_index += 1
        updated = False
        if self.frame_index % c.update_period == 0 and rho_est > c.update_rho_min:
            self.reference = (1.0 - c.update_alpha) * self.reference + c.update_alpha * p_est
            updated = True
        resampled = ess < c.ess_resample_fraction * n
        if resampled:
            idx = systematic_resample(wts, self.rng)
            self.particles = p[idx]
            self.weights = np.full(n, 1.0 / n)
        self._bad = self._bad + 1 if float(rho.max()) < c.lost_rho else 0
        scale = float(np.exp(self.estimate[4]))
        return TrackState(
            center_px=(float(self.estimate[0]), float(self.estimate[1])),
            half_size_px=(float(self.half0[0] * scale), float(self.half0[1] * scale)),
            rho=rho_est,
            ess=ess,
            resampled=resampled,
            model_updated=updated,
            lost=self._bad >= c.lost_frames,
        )
