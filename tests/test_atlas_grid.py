"""The atlas's grid sampler rounds the requested number of samples down to a grid, and refuses too few."""

from __future__ import annotations

import numpy as np
import pytest

from ftqp import models
from ftqp.atlas import Sampler, run_atlas, sample, sample_count
from ftqp.atlas.sampling import grid_size
from ftqp.errors import InputError


@pytest.mark.parametrize("n", [1, 2, 3, 5, 7])
def test_the_grid_is_the_largest_with_at_most_the_samples_requested(n):
    # Brute force: the largest k with k**n <= samples, over every count near each grid size (and its k**n - 1).
    for k in range(2, 40 if n <= 3 else 12):
        for samples in (k**n - 1, k**n, k**n + 1, (k + 1) ** n - 1):
            if samples < 2**n:
                continue
            expected = max(j for j in range(2, k + 2) if j**n <= samples)
            assert grid_size(samples, n) == expected
            assert sample_count(Sampler.GRID, samples, n) == expected**n <= samples


def test_the_float_root_does_not_round_a_grid_up():
    # (20**7 - 1) ** (1/7) is within 3e-9 of 20: a float floor with a tolerance gives 20, one grid too many.
    assert grid_size(20**7 - 1, 7) == 19 and grid_size(20**7, 7) == 20
    assert grid_size(2**70, 7) ** 7 <= 2**70 < (grid_size(2**70, 7) + 1) ** 7


@pytest.mark.parametrize(("samples", "n"), [(1, 7), (127, 7), (3, 2), (1, 1)])
def test_fewer_samples_than_two_values_per_joint_is_an_input_error(samples, n):
    with pytest.raises(InputError, match=rf"grid sampler needs at least 2\*\*{n} = {2**n} samples"):
        sample_count(Sampler.GRID, samples, n)


def test_the_grid_holds_exactly_the_count_and_spans_the_joint_box(tmp_path):
    arm = models.paper_planar5()
    q = sample(Sampler.GRID, arm, 300, 0, 0, sample_count(Sampler.GRID, 300, 5))
    assert q.shape == (3**5, 5)  # 3**5 = 243 <= 300 < 4**5
    assert len(np.unique(q, axis=0)) == 243
    for j in range(5):
        assert np.unique(q[:, j]).size == 3
    run = run_atlas(arm, tmp_path / "grid.zarr", 300, sampler="grid", chunk_size=100, rows="xy", progress=False)
    assert run.configurations == 243
    with pytest.raises(InputError, match="grid sampler needs at least"):
        run_atlas(models.panda(), tmp_path / "few.zarr", 1, sampler="grid", progress=False)
    assert not (tmp_path / "few.zarr").exists()
