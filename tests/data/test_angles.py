"""Angle conventions: wrap180 edges and Unity quaternion -> yaw/pitch/roll against known rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gazemimic.data.angles import (
    circular_difference,
    quaternion_from_yaw_pitch_roll,
    quaternion_norm,
    wrap180,
    yaw_pitch_roll_from_quaternion,
)

S = math.sqrt(0.5)


@pytest.mark.parametrize(
    ("a", "expected"),
    [
        (0.0, 0.0),
        (180.0, 180.0),
        (-180.0, 180.0),
        (540.0, 180.0),
        (-540.0, 180.0),
        (360.0, 0.0),
        (359.0, -1.0),
        (181.0, -179.0),
        (-181.0, 179.0),
        (179.999, 179.999),
        (720.5, 0.5),
        (-0.0, 0.0),
    ],
)
def test_wrap180_edges(a: float, expected: float) -> None:
    assert float(wrap180(a)) == pytest.approx(expected, abs=1e-9)


def test_wrap180_range_and_nan() -> None:
    a = np.linspace(-1000, 1000, 20001)
    w = wrap180(a)
    assert np.all(w > -180) and np.all(w <= 180)
    np.testing.assert_allclose(np.cos(np.radians(w)), np.cos(np.radians(a)), atol=1e-9)
    assert np.isnan(wrap180(np.nan))
    # a tiny negative angle must not come back as -180 or outside the range
    assert -180 < float(wrap180(-1e-17)) <= 180


def test_circular_difference() -> None:
    assert float(circular_difference(179.0, -179.0)) == pytest.approx(-2.0)
    assert float(circular_difference(-179.0, 179.0)) == pytest.approx(2.0)
    assert float(circular_difference(10.0, 10.0)) == 0.0


@pytest.mark.parametrize(
    ("q", "yaw"),
    [
        ((0.0, 0.0, 0.0, 1.0), 0.0),  # identity
        ((0.0, S, 0.0, S), 90.0),  # +90 about y: forward (z) turns to +x, i.e. right
        ((0.0, -S, 0.0, S), -90.0),
        ((0.0, 1.0, 0.0, 0.0), 180.0),
        ((0.0, 0.0, 0.0, -1.0), 0.0),  # -q is the same rotation
        ((0.0, -S, 0.0, -S), 90.0),
    ],
)
def test_yaw_of_rotations_about_y(q: tuple[float, float, float, float], yaw: float) -> None:
    y, p, r = yaw_pitch_roll_from_quaternion(*q)
    assert float(y) == pytest.approx(yaw, abs=1e-9)
    assert float(p) == pytest.approx(0.0, abs=1e-9)
    assert float(r) == pytest.approx(0.0, abs=1e-9)


def test_pure_pitch_and_roll() -> None:
    # +30 about x (Unity: looking down) and +20 about z
    _, p, _ = yaw_pitch_roll_from_quaternion(math.sin(math.radians(15)), 0.0, 0.0, math.cos(math.radians(15)))
    assert float(p) == pytest.approx(30.0, abs=1e-9)
    _, _, r = yaw_pitch_roll_from_quaternion(0.0, 0.0, math.sin(math.radians(10)), math.cos(math.radians(10)))
    assert float(r) == pytest.approx(20.0, abs=1e-9)


def test_composed_yaw_and_pitch() -> None:
    # Unity applies pitch then yaw (q = qy * qx): yaw 45 right, pitch 30 down, written out by hand.
    hy, hp = math.radians(45 / 2), math.radians(30 / 2)
    q = (
        math.cos(hy) * math.sin(hp),
        math.sin(hy) * math.cos(hp),
        -math.sin(hy) * math.sin(hp),
        math.cos(hy) * math.cos(hp),
    )
    y, p, r = yaw_pitch_roll_from_quaternion(*q)
    assert (float(y), float(p), float(r)) == pytest.approx((45.0, 30.0, 0.0), abs=1e-9)
    np.testing.assert_allclose(quaternion_from_yaw_pitch_roll(45.0, 30.0, 0.0), q, atol=1e-15)


def test_round_trip_yaw_pitch_roll() -> None:
    rng = np.random.default_rng(0)
    yaw = rng.uniform(-180, 180, 1000)
    pitch = rng.uniform(-85, 85, 1000)
    roll = rng.uniform(-180, 180, 1000)
    q = quaternion_from_yaw_pitch_roll(yaw, pitch, roll)
    np.testing.assert_allclose(quaternion_norm(*q), 1.0, atol=1e-12)
    y, p, r = yaw_pitch_roll_from_quaternion(*q)
    assert np.max(np.abs(circular_difference(y, yaw))) < 1e-9
    assert np.max(np.abs(p - pitch)) < 1e-9
    assert np.max(np.abs(circular_difference(r, roll))) < 1e-9


def test_unnormalised_quaternion_and_gimbal_lock_are_nan_free() -> None:
    y, _, _ = yaw_pitch_roll_from_quaternion(0.0, 2 * S, 0.0, 2 * S)  # norm 2, same rotation
    assert float(y) == pytest.approx(90.0)
    # straight down (pitch 90) with rounding that pushes asin's argument past 1
    y, p, r = yaw_pitch_roll_from_quaternion(S * (1 + 1e-12), 0.0, 0.0, S * (1 + 1e-12))
    assert np.isfinite([y, p, r]).all()
    assert float(p) == pytest.approx(90.0)
