"""Kobuki odometry: encoder and timestamp wrap-around, gyro heading and its offset."""

from __future__ import annotations

import math

import pytest

from laserturret.devices.kobuki.codec import BasicSensorData, InertialSensor
from laserturret.devices.kobuki.odometry import (
    TICK_TO_M,
    WHEELBASE_M,
    KobukiOdometry,
    delta16,
)


def basic(ts: int, left: int, right: int) -> BasicSensorData:
    return BasicSensorData(ts & 0xFFFF, 0, 0, 0, left & 0xFFFF, right & 0xFFFF,
                           0, 0, 0, 0, 160, 0)


def gyro(deg: float, rate_deg_s: float = 0.0) -> InertialSensor:
    return InertialSensor(round(deg * 100), round(rate_deg_s * 100))


def test_delta16_handles_wrap_both_ways() -> None:
    assert delta16(5, 65530) == 11
    assert delta16(65530, 5) == -11
    assert delta16(100, 40) == 60


@pytest.mark.parametrize("direction", [1, -1])
def test_straight_line_through_encoder_and_timestamp_wrap(direction: int) -> None:
    odo = KobukiOdometry()
    start_enc, start_ts, step = 65400, 65400, 117  # ~0.5 m/s at 50 Hz
    for k in range(200):
        enc = start_enc + direction * step * k
        o = odo.update(basic(start_ts + 20 * k, enc, enc), gyro(30.0), k)
    assert o.pose.x_m == pytest.approx(direction * 199 * step * TICK_TO_M)
    assert o.pose.y_m == pytest.approx(0.0, abs=1e-12)
    assert o.pose.yaw_rad == pytest.approx(0.0)  # offset captured at the first reading
    assert o.v_mps == pytest.approx(direction * step * TICK_TO_M / 0.020)


def test_first_packet_only_initialises() -> None:
    odo = KobukiOdometry()
    o = odo.update(basic(0, 40000, 12), gyro(0.0), 0)
    assert (o.pose.x_m, o.pose.y_m, o.v_mps) == (0.0, 0.0, 0.0)


def test_gyro_heading_and_reset_recaptures_offset() -> None:
    odo = KobukiOdometry()
    odo.update(basic(0, 0, 0), gyro(-62.45), 0)
    o = odo.update(basic(20, 0, 0), gyro(-52.45, 5.0), 1)
    assert o.pose.yaw_rad == pytest.approx(math.radians(10.0))
    assert o.omega_radps == pytest.approx(math.radians(5.0))
    odo.reset()
    assert odo.odometry is not None and odo.odometry.pose.yaw_rad == 0.0
    o = odo.update(basic(40, 0, 0), gyro(-50.45), 2)
    assert o.pose.yaw_rad == pytest.approx(math.radians(2.0))
    assert (o.pose.x_m, o.pose.y_m) == (0.0, 0.0)


def test_gyro_heading_wraps_across_180() -> None:
    odo = KobukiOdometry()
    odo.update(basic(0, 0, 0), gyro(170.0), 0)
    o = odo.update(basic(20, 0, 0), gyro(-170.0), 1)
    assert o.pose.yaw_rad == pytest.approx(math.radians(20.0))


def test_encoder_heading_when_gyro_is_off() -> None:
    odo = KobukiOdometry(use_gyro_heading=False)
    quarter = round(math.pi / 4 * WHEELBASE_M / TICK_TO_M)  # wheel ticks for 90 deg
    odo.update(basic(0, 0, 0), gyro(0.0), 0)
    o = odo.update(basic(20, -quarter, quarter), gyro(77.0), 1)
    assert o.pose.yaw_rad == pytest.approx(math.pi / 2, abs=1e-3)
    assert (o.pose.x_m, o.pose.y_m) == pytest.approx((0.0, 0.0))


def test_arc_matches_exact_circle() -> None:
    # Drive a quarter circle of radius 1 m with the gyro giving the exact heading.
    odo = KobukiOdometry()
    n = 400
    r = 1.0
    left = right = 0.0
    o = odo.update(basic(0, 0, 0), gyro(0.0), 0)
    for k in range(1, n + 1):
        th = (math.pi / 2) * k / n
        left = (r - WHEELBASE_M / 2) * th / TICK_TO_M
        right = (r + WHEELBASE_M / 2) * th / TICK_TO_M
        o = odo.update(basic(20 * k, round(left), round(right)), gyro(math.degrees(th)), k)
    assert o.pose.x_m == pytest.approx(1.0, abs=2e-3)
    assert o.pose.y_m == pytest.approx(1.0, abs=2e-3)


def test_repeated_timestamp_reuses_last_dt() -> None:
    odo = KobukiOdometry()
    odo.update(basic(0, 0, 0), gyro(0.0), 0)
    odo.update(basic(10, 10, 10), gyro(0.0), 1)
    o = odo.update(basic(10, 20, 20), gyro(0.0), 2)
    assert o.v_mps == pytest.approx(10 * TICK_TO_M / 0.010)
