"""Quiet: a solver's complaints reach the caller as a status, never as output or a warning (docs/qp.md §7).

qpsolvers' adapters warn (``UserWarning``) when their solver stops short:
OSQP at its iteration cap, Clarabel when "AlmostSolved". ftqp reports that
in ``attempts`` and answers from its own active set; the warning must not
leak unless ``verbose=True`` (printed, recorded by ``catch_warnings`` or, under
``-W error``, raised from inside the adapter: an untyped exception on a
feasible problem). The cases are ``very_ill`` ones (tests/adversarial.py,
cond 1e8..1e12) on which OSQP reaches its cap.
"""

from __future__ import annotations

import threading
import warnings

import numpy as np
import pytest

import ftqp
from tests import adversarial

OSQP_CAPPED = (0, 3, 4, 7)
"""very_ill seeds on which OSQP stops at its iteration cap (``maximum iterations reached``)."""


def _capped(res: ftqp.QPResult) -> bool:
    return any("maximum iterations" in a.outcome for a in res.attempts)


@pytest.mark.parametrize("seed", OSQP_CAPPED)
def test_no_warning_escapes_a_silenced_solve(seed, capfd):
    case = adversarial.make_case(seed, "very_ill")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = case.solve(solver="osqp")
    assert _capped(res), res.attempts  # the case does make qpsolvers warn (the test can fail)
    assert res.certified
    assert [str(w.message) for w in caught] == []
    assert capfd.readouterr() == ("", "")


def test_warnings_as_errors_do_not_break_the_default_path():
    """Under ``-W error`` (warnings.simplefilter("error")) OSQP's warning was an exception from inside qpsolvers."""
    case = adversarial.make_case(OSQP_CAPPED[0], "very_ill")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = case.solve(solver="osqp")
    assert _capped(res) and res.certified


def test_verbose_lets_the_warning_through(capfd):
    case = adversarial.make_case(OSQP_CAPPED[0], "very_ill")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        case.solve(solver="osqp", verbose=True)
    capfd.readouterr()  # OSQP's log
    assert any("OSQP exited with status" in str(w.message) for w in caught)


def test_other_threads_still_get_qpsolvers_warnings():
    """The silencing is per thread: a direct qpsolvers call elsewhere warns as before (from the same line)."""
    import qpsolvers

    case = adversarial.make_case(OSQP_CAPPED[0], "very_ill")
    case.solve(solver="osqp")  # the adapter module is now wrapped
    prob = ftqp.build(case.J, case.qd, list(case.locked), case.ftqp_limits())
    caught: list = []

    def direct():
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            qpsolvers.solve_problem(prob.stage1, solver="osqp", max_iter=5, eps_abs=1e-12, eps_rel=0.0,
                                    raise_error=False)
        caught.extend(w)

    worker = threading.Thread(target=direct)
    worker.start()
    worker.join()
    exits = [w for w in caught if "OSQP exited with status" in str(w.message)]
    assert len(exits) == 1
    assert exits[0].filename.endswith("osqp_.py")  # the line that warns, as without ftqp


def test_clarabel_almost_solved_is_quiet(capfd):
    case = adversarial.make_case(3, "very_ill")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = case.solve(solver="clarabel")
    assert any("AlmostSolved" in a.outcome for a in res.attempts), res.attempts
    assert res.certified and not caught
    assert capfd.readouterr() == ("", "")


def test_no_runtime_warning_at_the_ends_of_the_floating_point_range():
    """Velocities of 1e-300..1e300 rad/s: the norms are taken without overflow, and numpy says nothing."""
    rng = np.random.default_rng(7)
    J = rng.standard_normal((3, 5))
    qd = rng.standard_normal(5)
    mask = np.zeros((1, 5), dtype=bool)
    mask[0, 1] = True
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for s in (1e-300, 1e-200, 1e160, 1e200, 1e300):
            ftqp.closed_form(J, qd * s, [1])
            ftqp.closed_form_batch(J[None], (qd * s)[None], mask)
            ftqp.solve_batch(J[None], (qd * s)[None], mask, ftqp.Limits(qd_max=0.1 * s))
            ftqp.solve(J, qd * s, [1], ftqp.Limits(qd_max=0.1 * s))
