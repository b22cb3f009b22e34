"""Head smoothing: the speed and yaw limits hold whatever the targets; frames map viewer -> NAO."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gazemimic.runtime.robots import SimRobot
from gazemimic.runtime.smoothing import HeadSmoother, robot_to_viewer_deg, viewer_to_robot_rad

DT = 0.1


def test_viewer_right_is_nao_negative_yaw():
    assert viewer_to_robot_rad(30.0) == pytest.approx(-math.pi / 6)  # right in the viewer's frame
    assert viewer_to_robot_rad(-90.0) == pytest.approx(math.pi / 2)  # left = NAO's + (counter-clockwise)
    assert robot_to_viewer_deg(viewer_to_robot_rad(12.5)) == pytest.approx(12.5)


def test_sim_robot_records_clamped_head_yaw():
    robot = SimRobot(max_yaw_deg=100.0)
    robot.command(45.0, 0.1, DT)
    robot.command(-150.0, 0.2, DT)
    assert robot.trajectory == [(0.1, pytest.approx(-math.pi / 4)), (0.2, pytest.approx(math.radians(100.0)))]
    assert robot.trajectory_deg()[0] == (0.1, pytest.approx(45.0))


@settings(max_examples=80, deadline=None)
@given(
    targets=st.lists(st.floats(-200, 200), min_size=1, max_size=60),
    hold=st.integers(1, 8),
    max_speed=st.floats(20, 400),
    limit=st.floats(10, 180),
)
def test_speed_and_yaw_limits_hold_for_any_targets(targets, hold, max_speed, limit):
    s = HeadSmoother(max_speed, limit)
    prev = 0.0
    for target in targets:
        for _ in range(hold):
            yaw = s.step(target, DT)
            assert abs(yaw - prev) <= max_speed * DT + 1e-9
            assert abs(yaw) <= limit + 1e-9
            prev = yaw


def test_the_loop_keeps_the_head_within_its_robot_s_own_pan_range(salience_model, tmp_path):
    """#26 §3: max_yaw_deg may exceed NAO's 119.5 for a robot whose pan joint turns further (ros2: limit=);
    a NAO (and the sim robot that stands in for one) still stops at 119.5."""
    from gazemimic.config import RuntimeParams
    from gazemimic.runtime.app import build_loop

    wide = RuntimeParams(max_yaw_deg=170.0)
    loop = build_loop(salience_model, "replay:", "sim", wide, duration_s=1.0, speed=100)
    assert loop.smoother.limit == 119.5
    s = HeadSmoother(600.0, 170.0, min_move_s=0.0, deadband_deg=0.0)
    for _ in range(30):
        yaw = s.step(150.0, DT)
    assert yaw == pytest.approx(150.0), "no NAO cap on a wider joint"


def test_minimum_jerk_reaches_the_target_smoothly_and_in_time():
    s = HeadSmoother(120.0, 119.5, min_move_s=0.3)
    yaws = [s.step(90.0, DT) for _ in range(25)]
    duration = 1.875 * 90 / 120  # 1.41 s: the peak speed of the profile equals the limit
    assert yaws[int(math.ceil(duration / DT))] == pytest.approx(90.0)
    speeds = [(b - a) / DT for a, b in zip([0.0, *yaws], yaws)]
    assert max(speeds) <= 120.0 + 1e-9
    peak = speeds.index(max(speeds))
    assert all(x <= y + 1e-9 for x, y in zip(speeds[:peak], speeds[1 : peak + 1])), "speeds up smoothly"
    assert speeds[0] < 10 and speeds[int(duration / DT)] < 15, "starts and ends slowly"


def test_small_target_changes_are_ignored_and_reversals_do_not_overshoot():
    s = HeadSmoother(120.0, 119.5, deadband_deg=2.0)
    for _ in range(20):
        s.step(40.0, DT)
    assert s.step(41.5, DT) == pytest.approx(40.0)
    s = HeadSmoother(120.0, 119.5)
    yaws = [s.step(100.0, DT) for _ in range(8)]
    yaws += [s.step(-40.0, DT) for _ in range(30)]
    assert max(yaws) <= yaws[7] + 120 * DT * 0.5, "a reversal brakes instead of swinging on"
    assert yaws[-1] == pytest.approx(-40.0)


def test_reset_starts_from_the_actual_head():
    s = HeadSmoother(120.0)
    s.reset(-60.0)
    assert s.step(-60.0, DT) == -60.0
    assert abs(s.step(60.0, DT) - -60.0) <= 12.0
