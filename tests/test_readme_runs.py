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


def test_the_planar_atlas_command_gives_the_workspace_numbers_the_readme_quotes(tmp_path):
    pytest.importorskip("dask")
    pytest.importorskip("zarr")
    pytest.importorskip("pyarrow")
    import numpy as np

    from ftqp.atlas import open_atlas

    prose = _paragraph("The map colours each cell")
    numbers = re.search(r"a ring ([\d.]+)-([\d.]+) m from its base \(up to ([\d.]+), against the bound "
                        r"sqrt\(3/5\) = ([\d.]+)\); within ([\d.]+) m of its base the best configuration keeps "
                        r"([\d.]+) at most, and beyond ([\d.]+) m ([\d.]+):", prose)
    ring_in, ring_out, peak, bound, base, at_base, far, beyond = map(float, numbers.groups())
    command = next(line for line in re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S)[1].splitlines()
                   if line.startswith("ftqp atlas paper_planar5"))
    argv = shlex.split(command)[1:]
    argv[argv.index("--out") + 1] = str(tmp_path / "planar5.zarr")
    assert main([*argv, "--no-progress"]) == 0
    atlas = open_atlas(tmp_path / "planar5.zarr")
    single = [f for f, S in enumerate(atlas.fault_sets) if len(S) == 1]
    worst = np.asarray(atlas.group["relative_manipulability"][:])[:, single].min(axis=1)
    r = np.hypot(*np.asarray(atlas.group["position"][:])[:, :2].T)
    # A cell's colour is the best worst case of the configurations in it: the maxima below are the map's.
    assert round(worst.max(), 2) == peak and ring_in <= r[worst.argmax()] <= ring_out
    assert round(np.sqrt(3 / 5), 2) == bound
    assert round(worst[r < base].max(), 2) == at_base
    assert round(worst[r > far].max(), 2) == beyond
    assert worst[(r >= ring_in) & (r <= ring_out)].max() > max(worst[r < base].max(), worst[r > far].max())


def test_the_optima_the_readme_quotes_for_the_panda_in_3d_and_the_elbows_of_iiwa7_and_pa10():
    """The 6-D Panda optimum is tests/test_atlas_optimum.py's; here the 3-D one and the elbow claim."""
    import numpy as np

    import ftqp
    from ftqp import models
    from ftqp.atlas.optimum import optimal_configuration

    prose = _paragraph("A chunk of 32768 Panda configurations")
    in_3d = float(re.search(r"and ([\d.]+) in 3-D; the iiwa7 and PA-10 tolerate no elbow fault in 6-D", prose).group(1))
    res = optimal_configuration(models.panda(), rows="xyz", samples=4096, refine=3, seed=0, starts=64, iterations=300)
    assert round(res.worst, 4) == in_3d and res.stationarity < 1e-6
    J = models.panda().jacobian(res.q, rows="xyz")
    assert min(ftqp.relative_manipulability(J, [k]) for k in range(7)) == pytest.approx(res.worst, rel=1e-12)
    rng = np.random.default_rng(0)
    for name in ("iiwa7", "pa10"):
        arm = models.get(name)
        J = arm.jacobian(rng.uniform(arm.q_min, arm.q_max, (500, arm.n)))
        assert max(ftqp.relative_manipulability(Jk, [3]) for Jk in J) < 1e-10, name  # joint 4, the elbow
