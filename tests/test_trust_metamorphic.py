"""Metamorphic relations on the adversarial and the standard campaign's cases (tests/trust_campaign.py).

J times 2^k or c, qd and every limit times 2^k or a, a zero task row, a row
split into four copies of its half (a duplicated row), rows rotated, joints
permuted, an idle locked joint (qd = 0), a healthy joint that moves nothing (a
zero column) or cannot move (a zero-width box at u = 0): the same status
always, the mapped answer to 1e-9 of ||u|| where the relation is bit for bit
in floating point (powers of two, an idle locked joint) or cond(J_H) < 1e4.
"""

from __future__ import annotations

import pytest

from tests import cases as standard
from tests import trust_campaign


def _check(cases):
    outcomes = trust_campaign.metamorphic_part(cases)
    assert len(outcomes) > 0.9 * len(cases) * len(trust_campaign.RELATIONS)
    bad = [o for o in outcomes if o.kind != "ok"]
    assert not bad, f"{len(bad)} of {len(outcomes)}:\n" + "\n".join(o.describe() for o in bad[:15])


def test_metamorphic_relations_on_the_adversarial_families():
    _check(trust_campaign.cases(140, 0))


@pytest.mark.parametrize("start", [2000])
def test_metamorphic_relations_on_the_standard_families(start):
    _check([standard.make_case(seed) for seed in range(start, start + 100)])
