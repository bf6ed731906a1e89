"""ftqp.qp.scaling.Scaling.of at the edges of its domain (mutation testing of the core, docs/testing.md).

The range guard is checked directly: ``ftqp.solve`` refuses such norms earlier, in its input
checks, so only a direct call reaches it.
"""

from __future__ import annotations

import numpy as np
import pytest

from ftqp.errors import InputError
from ftqp.qp.scaling import Scaling

MESSAGE = ("||J_H|| or the lost contribution ||b|| = ||J[:, locked] @ qd[locked]|| exceeds the "
           "floating-point range (1.8e308); rescale J or qd (the answer scales with them)")


@pytest.mark.parametrize("beyond", ["J_H", "b"])
def test_one_norm_beyond_the_floating_point_range_is_refused_with_its_message(beyond):
    # Every entry is finite; only the norm (sqrt(6) * 1.5e308 or sqrt(3) * 1.5e308) is not.
    J_H = np.full((3, 2), 1.5e308) if beyond == "J_H" else np.eye(3, 2)
    b = np.full(3, 1.5e308) if beyond == "b" else np.ones(3)
    with pytest.raises(InputError) as info:
        Scaling.of(J_H, b, -np.ones(2), np.ones(2))
    assert str(info.value) == MESSAGE


def test_no_lost_contribution_and_no_bound_at_all_gives_unit_scales():
    # No healthy column and nothing lost: nothing to measure a velocity scale by.
    s = Scaling.of(np.zeros((3, 0)), np.zeros(3), np.zeros(0), np.zeros(0))
    assert (s.jacobian, s.velocity, s.jacobian_norm, s.b_norm) == (1.0, 1.0, 0.0, 0.0)
