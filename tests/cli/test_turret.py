"""``laserturret turret aim`` and ``turret precision``: output, exit codes, the floor map."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from laserturret.cli import COMMAND_MODULES, main
from laserturret.cli.turret import MAP_CELLS, _floor_map
from laserturret.config import load_settings
from laserturret.runtime.compose import build_turret

from .figures import matplotlib_fonts  # noqa: F401 - the autouse fixture, applied here
from .figures import run_cli as _run


def test_turret_is_registered() -> None:
    assert "turret" in COMMAND_MODULES


def test_aim_json_floor(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "turret", "aim", "2", "1", "0", "--json")
    assert code == 0
    r = json.loads(out)
    for key in ("pan_rad", "tilt_rad", "beam_origin", "beam_dir", "hit", "quantized",
                "quantization_error_m"):
        assert key in r
    np.testing.assert_allclose(r["hit"], [2.0, 1.0, 0.0], atol=1e-9)
    assert r["pan_rad"] == pytest.approx(np.arctan2(1.0, 2.0))
    assert np.linalg.norm(r["beam_dir"]) == pytest.approx(1.0)
    # The beam origin sits offset_m from the tilt axis (default offset model).
    assert np.linalg.norm(np.subtract(r["beam_origin"], [0, 0, 0.30])) == pytest.approx(0.075)
    q = r["quantized"]
    assert q["servo"] == "mx64" and isinstance(q["pan_steps"], int)
    # One MX-64 step at ~2.2 m moves the dot by at most a couple of centimetres.
    assert 0.0 <= r["quantization_error_m"] < 0.02
    np.testing.assert_allclose(
        np.linalg.norm(np.subtract(q["hit"], r["hit"])), r["quantization_error_m"]
    )


def test_aim_plane_at_height(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "turret", "aim", "1.5", "-0.5", "0.1", "--json")
    assert code == 0
    np.testing.assert_allclose(json.loads(out)["hit"], [1.5, -0.5, 0.1], atol=1e-9)


def test_aim_wall(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "turret", "aim", "3", "0.5", "0.2", "--plane", "wall", "--json")
    assert code == 0
    r = json.loads(out)
    assert r["plane"] == "wall"
    np.testing.assert_allclose(r["hit"], [3.0, 0.5, 0.2], atol=1e-9)


def test_aim_off_wall_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, "turret", "aim", "2", "0", "0.2", "--plane", "wall")
    assert code == 2
    assert "not on the wall plane" in err


@pytest.mark.parametrize(
    ("xyz", "reason"),
    [(("9", "0", "0"), "beyond_range"), (("0.01", "0", "0"), "joint_limit"),
     (("2", "0", "0.5"), "above_horizon")],
)
def test_aim_unreachable_exits_3_with_reason(
    capsys: pytest.CaptureFixture[str], xyz: tuple[str, str, str], reason: str
) -> None:
    code, out, err = _run(capsys, "turret", "aim", *xyz, "--json")
    assert code == 3
    assert reason in err
    r = json.loads(out)
    assert r == {"reachable": False, "reason": reason, "detail": r["detail"]}


@pytest.mark.parametrize("xyz", [("nan", "0", "0"), ("1", "0", "inf")])
def test_aim_non_finite_target_is_bad_input(
    xyz: tuple[str, str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["turret", "aim", *xyz, "--json"])
    out, err = capsys.readouterr()
    assert exc.value.code == 2 and out == "" and "finite" in err


def test_aim_text(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "turret", "aim", "1", "0", "0")
    assert code == 0
    assert "offset turret" in out and "tilt" in out and "dot error" in out


def test_aim_uses_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[turret]\nmodel = "coaxial"\nservo = "ax12"\n')
    code, out, _ = _run(capsys, "--config", str(cfg), "turret", "aim", "1", "0", "0", "--json")
    assert code == 0
    r = json.loads(out)
    assert r["model"] == "coaxial" and r["quantized"]["servo"] == "ax12"
    np.testing.assert_allclose(r["beam_origin"], [0.0, 0.0, 0.30], atol=1e-12)


def test_precision_summary(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "turret", "precision", "--servo", "ax12")
    assert code == 0
    r = json.loads(out)
    assert r["servo"] == "ax12" and r["step_deg"] == pytest.approx(300 / 1024)
    rows = r["floor"]
    assert [row["distance_m"] for row in rows] == [1.0, 2.0, 3.0, 4.0]
    worst = [row["max_step_m"] for row in rows]
    assert worst == sorted(worst)
    for row in rows:
        assert row["max_step_m"] == max(row["pan_step_m"], row["tilt_step_m"])
    assert "map" not in r


def test_precision_mx64_is_finer(capsys: pytest.CaptureFixture[str]) -> None:
    _, ax, _ = _run(capsys, "turret", "precision", "--servo", "ax12")
    _, mx, _ = _run(capsys, "turret", "precision", "--servo", "mx64")
    for a, m in zip(json.loads(ax)["floor"], json.loads(mx)["floor"], strict=True):
        assert m["max_step_m"] < a["max_step_m"] / 3


def test_floor_map_values() -> None:
    turret = build_turret(load_settings(None).turret)
    grid = _floor_map(turret, "mx64", 2.0)
    n = MAP_CELLS
    assert grid.shape == (n, n)
    centre = n // 2
    assert np.isnan(grid[centre, centre])  # right under the turret: unreachable
    assert np.isnan(grid[n - 1, centre])  # straight behind: beyond the pan limits
    assert np.isfinite(grid[n // 4, centre])  # 1 m ahead: a value
    assert grid[n // 8, centre] > grid[centre - n // 8, centre]  # farther ahead is coarser


def test_precision_writes_png_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "map.png"
    code, out, _ = _run(capsys, "turret", "precision", "--radius", "2", "--out", str(png))
    assert code == 0
    meta = json.loads(out)["map"]
    assert meta["radius_m"] == 2.0 and meta["out"] == str(png)
    assert meta["scale_mm"] == [0.1, 300.0] and meta["cells"] == MAP_CELLS
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert width > 600 and height > 500  # a figure with axes and a colour bar, not bare cells


def test_precision_bad_radius_is_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["turret", "precision", "--radius", "-1"])
    assert exc.value.code == 2


def test_precision_unwritable_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, "turret", "precision", "--radius", "0.5",
                        "--out", str(tmp_path / "missing" / "map.png"))
    assert code == 2 and "cannot write" in err


def test_aim_reads_negative_scientific_notation_as_a_number(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(capsys, "turret", "aim", "2", "-1e0", "0", "--json")
    assert code == 0, err
    assert json.loads(out)["target"] == [2.0, -1.0, 0.0]


@pytest.mark.parametrize("bad", ["nan", "1e308", "abc"])
def test_aim_refuses_a_non_finite_or_huge_coordinate(
        capsys: pytest.CaptureFixture[str], bad: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["turret", "aim", "2", bad, "0"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument y" in err and bad in err and "Traceback" not in err


def test_precision_radius_that_is_not_a_number_says_so(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["turret", "precision", "--radius", "abc"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--radius: must be a positive number, got 'abc'" in err and "_positive" not in err
