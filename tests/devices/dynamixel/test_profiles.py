"""Servo profiles: the addresses and ranges of reference sections 7.2 and 8.2."""

from __future__ import annotations

import itertools
import math

import pytest

from laserturret.devices.dynamixel.profiles import AX12, MX64_P1, MX64_P2, get_profile
from laserturret.errors import ConfigError


def test_role_registers_match_the_reference() -> None:
    for p in (AX12, MX64_P1):
        assert (p.goal_position.address, p.goal_position.size) == (30, 2)
        assert p.speed_limit.address == 32 and p.present_position.address == 36
        assert p.reg("status_return_level").address == 16
        assert p.reg("torque_enable").address == 24
    assert (MX64_P2.goal_position.address, MX64_P2.goal_position.size) == (116, 4)
    assert MX64_P2.reg("operating_mode").address == 11
    assert MX64_P2.reg("status_return_level").address == 68
    assert MX64_P2.speed_limit.address == 112 and MX64_P2.present_position.address == 132


def test_models_resolution_and_baud() -> None:
    assert (AX12.model_number, MX64_P1.model_number, MX64_P2.model_number) == (12, 310, 311)
    assert math.degrees(AX12.rad_per_tick) == pytest.approx(0.293, abs=1e-3)
    assert math.degrees(MX64_P2.rad_per_tick) == pytest.approx(0.088, abs=1e-3)
    assert AX12.default_baud == 1_000_000 and MX64_P1.default_baud == 57600
    assert AX12.baud_bps(1) == 1_000_000 and MX64_P1.baud_bps(34) == 57142
    assert MX64_P2.baud_bps(3) == 1_000_000


def test_health_block_is_one_contiguous_read() -> None:
    assert AX12.health_block == (36, 8)
    assert MX64_P2.health_block == (126, 21)


def test_registers_do_not_overlap() -> None:
    for p in (AX12, MX64_P1, MX64_P2):
        regs = sorted(p.registers, key=lambda r: r.address)
        for a, b in itertools.pairwise(regs):
            assert a.end <= b.address, (p.key, a.name, b.name)


def test_unknown_profile() -> None:
    with pytest.raises(ConfigError, match="unknown servo profile 'xl320'"):
        get_profile("xl320")


def test_baud_register_inverts_baud_bps() -> None:
    assert AX12.baud_register(1_000_000) == 1
    assert MX64_P1.baud_register(57600) == 34
    assert MX64_P2.baud_register(57600) == 1 and MX64_P2.baud_register(1_000_000) == 3
    with pytest.raises(ConfigError, match="AX-12A cannot run at 3000000"):
        AX12.baud_register(3_000_000)


def test_two_point_zero_firmware_on_protocol_one() -> None:
    p = get_profile("mx64-p2-p1")
    assert (p.protocol, p.table, p.model_number) == (1, 2, 311)
    assert p.goal_position == MX64_P2.goal_position
    assert p.reg("protocol_type").default == 1
    # Every register of the 2.0 table stays addressable with P1's one-byte addresses.
    assert max(r.address for r in p.registers) < 256
