"""The gyro-fused heading (synth.realism.odometry with a [gyro] source): its bias and its
noise against hand derivations and a brute-force ensemble over seeds."""

import dataclasses
import math

import numpy as np
import pytest

from synth.realism.odometry import PlanarMotion
from synth.realism.profile import load_realism

REAL = load_realism("realistic")


def _motion(seed=0, bias=0.0, noise=0.0, ground="sand"):
    body = dataclasses.replace(
        REAL.body, max_accel_m_s2=1e9, max_yaw_accel_deg_s2=1e9, heading_drift_deg_per_m=0.0
    )
    gyro = dataclasses.replace(
        REAL.gyro, enabled=True, bias_spread_deg_s=bias, noise_density_deg_s_rt_hz=noise
    )
    return PlanarMotion(body, ground, (0.0, 0.0, 0.0), seed, gyro=gyro)


def test_an_exact_gyro_reads_the_true_heading_through_a_slipping_turn():
    m = _motion()
    m.command(0.0, 0.5)  # 1 rad of wheel yaw in 2 s; sand's yaw slip turns the body less
    m.advance_to(2.0)
    assert m.true[2] == pytest.approx(1.0 * (1 - REAL.body.yaw_slip_sand), rel=1e-7)
    assert m.odom[2] == pytest.approx(m.true[2], abs=1e-12)  # the wheels would say 1.0
    # the position still comes from the wheels: they over-report the distance by the slip
    m.command(1.0, 0.0)
    m.advance_to(4.0)
    d_odom = math.hypot(m.odom[0], m.odom[1])
    assert d_odom == pytest.approx(2.0, rel=1e-7)


def test_the_bias_turns_the_heading_at_a_constant_rate_within_its_spread():
    rates = []
    for seed in range(20):
        m = _motion(seed, bias=0.1)
        m.advance_to(100.0)  # standing still: the heading drifts by the bias alone
        rates.append(math.degrees(m.odom[2] - m.true[2]) / 100.0)
    assert max(abs(r) for r in rates) <= 0.1
    assert np.std(rates) > 0.02  # drawn per unit, not one value


def test_the_noise_is_a_random_walk_of_its_density():
    # brute force: 400 seeds, heading error after 100 s in steps of 0.1 s; the spread of a
    # white-noise rate's integral is density x sqrt(t)
    errs = []
    for seed in range(400):
        m = _motion(seed, noise=0.014)
        for k in range(1, 1001):
            m.advance_to(0.1 * k)
        errs.append(math.degrees(m.odom[2]))
    want = 0.014 * math.sqrt(100.0)
    # the sample std of 400 normals lies within 10 % of the truth with > 99.5 % probability
    assert np.std(errs) == pytest.approx(want, rel=0.1)
    assert abs(np.mean(errs)) < 4 * want / math.sqrt(400)
