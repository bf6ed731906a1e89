"""A backend whose answers a test scripts, for the paths of ``ftqp.solve`` that a real solver rarely takes.

Each call of :meth:`Scripted.solve` takes the next entry of ``answers``, a function of the normalised
``qpsolvers.Problem`` that returns a ``qpsolvers.Solution``; the last entry answers every later call.
Every call is recorded (problem, initvals, verbose, time_limit). :func:`daqp` answers as DAQP does.
"""

from __future__ import annotations

import time

import numpy as np

from ftqp.backends import registry
from ftqp.backends.base import Backend, make_solution


def daqp(problem):
    """DAQP's own answer (a real solver), through ftqp's DAQP adapter."""
    return registry.get("daqp").solve(problem)


def failing(status: str = "numerical trouble"):
    return lambda problem: make_solution(problem, None, False, status)


def answering(x_of, status: str = "solved", iterations: int | None = 7, z_box=None):
    """A found answer ``x_of(problem)`` with the given status and iteration count."""
    return lambda problem: make_solution(problem, x_of(problem), True, status, iterations, z_box=z_box)


def nudged(dx: np.ndarray, status: str = "solved", iterations: int | None = 7):
    """DAQP's answer moved by ``dx`` (on the first ``len(dx)`` variables): an answer that polishing must repair."""
    def answer(problem):
        out = daqp(problem)
        x = out.x.copy()
        x[: len(dx)] += dx
        return make_solution(problem, x, True, status, iterations, z_box=out.z_box)
    return answer


class Scripted(Backend):
    """A backend that answers from a script and records its calls.

    ``lexicographic``, if given, is the answer of :meth:`solve_lexicographic`: a function of
    ``(J_H, b, lb, ub)`` (normalised) that returns a Solution; otherwise the backend has no such method.
    """

    name = "scripted"

    def __init__(self, *answers, warm_start: bool = False, lexicographic=None, sleep: float = 0.0):
        self.answers = list(answers) or [daqp]
        self.calls: list[dict] = []
        self.lexicographic_calls: list[dict] = []
        self.warm_start = warm_start
        self.sleep = sleep
        if lexicographic is not None:
            def solve_lexicographic(J_H, b, lb, ub, *, verbose=False, time_limit=None):
                self.lexicographic_calls.append(
                    {"J_H": J_H, "b": b, "lb": lb, "ub": ub, "verbose": verbose, "time_limit": time_limit})
                return lexicographic(J_H, b, lb, ub)
            self.solve_lexicographic = solve_lexicographic

    def solve(self, problem, *, initvals=None, verbose=False, time_limit=None):
        self.calls.append({"problem": problem, "initvals": initvals, "verbose": verbose, "time_limit": time_limit})
        if self.sleep:
            time.sleep(self.sleep)
        answer = self.answers[min(len(self.calls), len(self.answers)) - 1]
        return answer(problem)


__all__ = ["Scripted", "answering", "daqp", "failing", "nudged"]
