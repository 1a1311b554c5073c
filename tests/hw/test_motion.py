"""Trapezoidal profiles: durations the limits imply, and retargeting mid-move."""

import math

import numpy as np
import pytest

from hw.motion import MoveProfile, move_duration


def test_forty_degree_step_takes_what_the_limits_imply():
    v, a = math.radians(100), math.radians(400)
    d = math.radians(40)
    # reaches 100 deg/s after 0.25 s and 12.5 deg; cruises 15 deg in 0.15 s; total 0.65 s
    assert move_duration(d, v, a) == pytest.approx(0.65, abs=1e-12)
    # short moves are triangular: 2*sqrt(d/a)
    assert move_duration(math.radians(4), v, a) == pytest.approx(2 * math.sqrt(4 / 400))


def test_profile_reaches_goal_within_limits_from_any_state():
    rng = np.random.default_rng(0)
    for _ in range(500):
        s, v0, g = rng.normal(size=3) * 2
        vm, am = rng.uniform(0.2, 3, 2)
        v0 = float(np.clip(v0, -vm, vm))
        m = MoveProfile.plan(1.0, s, v0, g, vm, am)
        ts = np.linspace(1.0, m.end_s, 400)
        pv = np.array([m.at(t) for t in ts])
        assert pv[0] == pytest.approx([s, v0])
        assert pv[-1, 0] == pytest.approx(g, abs=1e-9)
        assert np.all(np.abs(pv[:, 1]) <= vm + 1e-9)
        acc = np.diff(pv[:, 1]) / np.diff(ts)
        assert np.all(np.abs(acc) <= am * (1 + 1e-6) + 1e-9)
        assert m.at(m.end_s - 1e-9)[1] == pytest.approx(0.0, abs=1e-6)


def test_rest_to_rest_duration_matches_move_duration():
    rng = np.random.default_rng(3)
    for _ in range(200):
        d, vm, am = rng.uniform(-3, 3), *rng.uniform(0.1, 4, 2)
        m = MoveProfile.plan(0.0, 0.0, 0.0, d, vm, am)
        assert m.end_s == pytest.approx(move_duration(d, vm, am), rel=1e-12, abs=1e-15)


def test_a_lower_speed_cap_mid_move_slows_down_within_the_acceleration_limit():
    rng = np.random.default_rng(7)
    for _ in range(300):
        vm, am = rng.uniform(0.2, 2, 2)
        v0 = rng.choice([-1, 1]) * vm * rng.uniform(1.2, 5)  # faster than the new cap
        s, g = rng.normal(size=2) * 2
        m = MoveProfile.plan(0.0, s, v0, g, vm, am)
        ts = np.linspace(0.0, m.end_s, 600)
        pv = np.array([m.at(t) for t in ts])
        assert pv[0] == pytest.approx([s, v0])
        assert pv[-1, 0] == pytest.approx(g, abs=1e-9)
        acc = np.diff(pv[:, 1]) / np.diff(ts)
        assert np.all(np.abs(acc) <= am * (1 + 1e-6) + 1e-9)
        # once slowed to the cap it never exceeds it again
        t_cap = (abs(v0) - vm) / am
        assert np.all(np.abs(pv[ts > t_cap + 1e-9, 1]) <= vm + 1e-9)
