"""Logging: JSON lines off a terminal, readable text on one."""

from __future__ import annotations

import io
import json

from laserturret.log import configure_logging, get_logger


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_json_lines_when_not_a_terminal() -> None:
    out = io.StringIO()
    configure_logging("auto", "info", stream=out)
    get_logger("test").info("servo_started", servo_id=1)
    record = json.loads(out.getvalue().strip())
    assert record["event"] == "servo_started"
    assert record["servo_id"] == 1 and record["component"] == "test" and record["level"] == "info"


def test_console_on_a_terminal() -> None:
    out = Tty()
    configure_logging("auto", "info", stream=out)
    get_logger("test").warning("link_lost", device="imu")
    text = out.getvalue()
    assert "link_lost" in text and "device" in text
    assert not text.lstrip().startswith("{")


def test_level_filters() -> None:
    out = io.StringIO()
    configure_logging("json", "warning", stream=out)
    get_logger("test").info("hidden")
    get_logger("test").error("shown")
    lines = out.getvalue().strip().splitlines()
    assert [json.loads(x)["event"] for x in lines] == ["shown"]


def test_logger_created_before_configuration_follows_it() -> None:
    early = get_logger("early")
    out = io.StringIO()
    configure_logging("json", "info", stream=out)
    early.info("late_config")
    assert json.loads(out.getvalue())["event"] == "late_config"
