"""What the CLI tests that draw figures share: matplotlib's fonts opened before the leak
check, and running a command with its output captured."""

from __future__ import annotations

import pytest

from laserturret.cli import main

from ..report.conftest import render_once


@pytest.fixture(scope="module", autouse=True)
def matplotlib_fonts() -> None:
    """Open matplotlib's fonts before the leak check's snapshot (see ``render_once``)."""
    render_once()


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """``laserturret ARGV``: exit code, stdout, stderr."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err
