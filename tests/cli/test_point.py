"""``laserturret point``: ray and floor point for a quaternion."""

from __future__ import annotations

import json

import numpy as np
import pytest

from laserturret.cli import main
from laserturret.config import Settings
from laserturret.runtime.compose import build_pointing


def run_json(capsys: pytest.CaptureFixture[str], *quat: float) -> tuple[int, dict[str, object]]:
    code = main(["point", *(str(c) for c in quat), "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_point_at_floor_target(capsys: pytest.CaptureFixture[str]) -> None:
    s = Settings()
    q = build_pointing(s.body, s.pointing).quat_pointing_at([2.0, -1.0, 0.0])
    code, out = run_json(capsys, q[3], q[0], q[1], q[2])
    assert code == 0
    np.testing.assert_allclose(out["floor_point"], [2.0, -1.0, 0.0], atol=1e-5)  # type: ignore[arg-type]
    assert out["frame"] == "human_footprint"


def test_point_above_horizon_exits_3(capsys: pytest.CaptureFixture[str]) -> None:
    # -90 deg about x takes the arm (sensor -y with the default mount) straight up.
    code, out = run_json(capsys, 0.7071067811865476, -0.7071067811865476, 0.0, 0.0)
    assert code == 3
    assert out["floor_point"] is None
    assert out["reason"] == "ray points at or above the horizon"


@pytest.mark.parametrize(
    "q", [["0", "0", "0", "0"], ["nan", "0", "0", "1"], ["1", "inf", "0", "0"]]
)
def test_zero_or_non_finite_quaternion_exits_2(
    q: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["point", *q]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "quaternion" in captured.err


def test_human_readable_output(capsys: pytest.CaptureFixture[str]) -> None:
    s = Settings()
    q = build_pointing(s.body, s.pointing).quat_pointing_at([1.0, 1.0, 0.0])
    assert main(["point", str(q[3]), str(q[0]), str(q[1]), str(q[2])]) == 0
    assert "floor point" in capsys.readouterr().out


def test_huge_quaternion_is_normalised_not_overflowed(
        capsys: pytest.CaptureFixture[str]) -> None:
    code_big, big = run_json(capsys, 1e154, 1e154, 0.0, 0.0)
    code_unit, unit = run_json(capsys, 1.0, 1.0, 0.0, 0.0)
    assert code_big == code_unit
    assert big == unit  # the same direction, not an identity ray from an infinite norm


def test_negative_number_in_scientific_notation_is_a_number(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out = run_json(capsys, 1.0, "-1e-1", 0.0, 0.0)  # type: ignore[arg-type]
    code_plain, plain = run_json(capsys, 1.0, -0.1, 0.0, 0.0)
    assert (code, out) == (code_plain, plain)
