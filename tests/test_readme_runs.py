"""The README's prose quotes runs of documented commands: rerun them and compare the quoted numbers."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from ftqp.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"


def _paragraph(start: str) -> str:
    text = " ".join(README.read_text().split())
    return text[text.index(start):].split("![", 1)[0]


def test_the_ur5_simulate_run_prints_the_jump_and_velocity_error_the_readme_quotes(tmp_path, capsys):
    pytest.importorskip("pinocchio")
    prose = _paragraph("Any arm runs there:")
    command = shlex.split(re.search(r"`(ftqp simulate [^`]+)`", prose).group(1))
    jump = float(re.search(r"no jump at the fault instant \(below ([\de.+-]+) m/s\)", prose).group(1))
    error = float(re.search(r"stays within ([\de.+-]+) m/s of the healthy", prose).group(1))
    assert "with no limit broken" in prose
    out = tmp_path / "ur5"
    assert main([*command[1:], "--no-plots", "--no-csv", "--out", str(out)]) == 0
    capsys.readouterr()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["max_jump_norm"] < jump <= 1e-15  # rounding noise: the closed form has no jump here
    assert f"{metrics['max_velocity_error']:.1e}" == f"{error:.1e}"
    assert metrics["limit_violations"] == 0
