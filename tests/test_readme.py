"""The README is the front door: its commands and its example must be true."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


def test_first_commands_install_and_run_the_paper_and_the_tests():
    first = blocks("bash")[0].splitlines()
    assert first[0].split("#")[0].strip() == "pip install . && ftqp paper"
    assert first[1].split("#")[0].strip() == 'pip install ".[test]" && python -m pytest'
    ci = (README.parent / ".ci" / "run").read_text()
    assert "python -m pytest" in ci and 'install --quiet ".[test]"' in ci


@pytest.mark.parametrize("index", range(len(blocks("python"))))
def test_python_examples_run_as_written_and_print_what_they_say(index):
    code = blocks("python")[index]
    if "models.robot(" in code or "from_urdf(" in code:
        pytest.importorskip("pinocchio")  # the urdf extra: without it the example says what to install
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {})
    printed = out.getvalue().splitlines()
    expected = [line.split("# ")[1].split(" rad/s")[0].split(":")[0].strip()
                for line in code.splitlines() if line.startswith("print(")]
    assert len(printed) == len(expected)
    for got, want in zip(printed, expected, strict=True):
        assert got.split() == want.split()


def test_every_linked_file_exists():
    text = README.read_text()
    paths = re.findall(r"\]\(([^)#]+)\)", text) + re.findall(r"`((?:docs|benchmarks)/[\w./-]+\.(?:md|png))`", text)
    assert paths
    for path in paths:
        assert (README.parent / path).is_file(), path


def test_readme_quotes_every_target_of_the_committed_benchmark_report():
    report = (README.parent / "benchmarks" / "results" / "REPORT.md").read_text()
    section = report.split("## Targets", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and not line.startswith("| target")]
    assert len(rows) >= 5  # the report's targets (issues 8 and 14), as many as it measured
    text = README.read_text()
    for row in rows:
        assert row in text, row


def test_readme_quotes_the_committed_report_s_problem_counts_and_shifted_geometric_means():
    report = (README.parent / "benchmarks" / "results" / "REPORT.md").read_text()
    text = " ".join(README.read_text().split())
    cold = report.split("### default, cold start", 1)[1].split("\n### ", 1)[0]
    rows = [line.split("|")[1:-1] for line in cold.splitlines() if line.startswith("| ") and "solver" not in line]
    shgeom = {cells[0].strip(): float(cells[3]) for cells in rows}
    problems = {int(cells[1]) for cells in rows}
    success = {float(cells[2]) for cells in rows}
    # The sentence ranks the six backends, fastest first, each with its shifted geometric mean.
    sentence = text.split("DAQP is the fastest", 1)[1].split("Without polishing", 1)[0]
    quoted = re.findall(r"(DAQP|quadprog|PIQP|OSQP|Clarabel|casadi:qpoases) \((?:shifted geometric mean )?([\d.]+)\)",
                        "DAQP" + sentence)
    names = [name.lower() for name, _ in quoted]
    assert sorted(names) == sorted(["daqp", "quadprog", "piqp", "osqp", "clarabel", "casadi:qpoases"])
    assert [round(shgeom[n], 1) for n in names] == [float(v) for _, v in quoted]
    assert sorted(shgeom, key=shgeom.get) == names
    total = int(re.search(r"compares every backend of `ftqp.solvers\(\)` on (\d+) fault-recovery", text).group(1))
    assert problems == {total}
    near = re.search(r"every backend succeeds on all (\d+) problems of the families without the near-singular one, "
                     r"and on (\d+) of the (\d+) near-singular ones", text)
    rest, ok, singular = map(int, near.groups())
    assert f"| near_singular | {singular} |" in report and rest + singular == total
    assert success == {round(100 * (rest + ok) / total, 1)}
