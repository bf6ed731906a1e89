"""Configurations of an atlas, chunk by chunk and reproducibly.

Every sampler produces the configurations ``start .. stop - 1`` of a fixed
sequence without producing the others, so a chunk computed on any worker, in
any order, or again after an interruption, holds the same configurations.
"""

from __future__ import annotations

from enum import Enum
from numbers import Integral

import numpy as np
from scipy.stats import qmc

from .._validation import count
from ..arms.protocol import joint_box  # ftqp.arms owns the box; optimum.py imports it from here
from ..errors import InputError, UnknownNameError


class Sampler(str, Enum):
    """How the configurations of an atlas are chosen."""

    UNIFORM = "uniform"
    """Independent uniform draws within the joint limits (seeded per chunk)."""
    SOBOL = "sobol"
    """A scrambled Sobol' sequence within the joint limits (scipy.stats.qmc)."""
    GRID = "grid"
    """A regular grid of ``k`` values per joint, the largest with ``k**n <= samples`` (``k >= 2``), for planar arms."""


def grid_size(samples: int, n: int) -> int:
    """Values per joint ``k`` of the largest grid with at most ``samples`` points: ``k**n <= samples < (k+1)**n``.

    Raises :class:`ftqp.errors.InputError` when ``samples < 2**n``: a grid needs two values per joint.
    """
    if samples < 2**n:
        raise InputError(f"the grid sampler needs at least 2**{n} = {2**n} samples for an arm of {n} joints "
                         f"(two values per joint), got {samples}; use sobol or uniform for fewer")
    k = round(samples ** (1.0 / n))
    while k**n > samples:  # the float root can be a little off either way: settle in integers
        k -= 1
    while (k + 1) ** n <= samples:
        k += 1
    return k


def as_sampler(value) -> Sampler:
    """A :class:`Sampler` from itself or its name (``"uniform"``, ``"sobol"``, ``"grid"``)."""
    try:
        return value if isinstance(value, Sampler) else Sampler(value)
    except ValueError:
        raise UnknownNameError(f"unknown sampler {value!r}; use one of {[s.value for s in Sampler]}") from None


def sample_count(sampler: Sampler, samples: int, n: int) -> int:
    """Number of configurations the sampler produces for ``samples`` requested: ``samples``, or the grid's ``k**n``
    rounded down to the largest grid with ``k**n <= samples``, ``k >= 2``."""
    sampler, n = as_sampler(sampler), count(n, "n", 1)
    if isinstance(samples, bool) or not isinstance(samples, Integral) or samples < 1:
        raise InputError(f"the number of samples must be a whole number of at least 1, got {samples!r}")
    if sampler is Sampler.GRID:
        return grid_size(samples, n) ** n
    return int(samples)


def sample(sampler: Sampler, arm, samples: int, seed: int, start: int, stop: int) -> np.ndarray:
    """Configurations ``start .. stop - 1`` of the sequence, shape ``(stop - start, n)`` (rad or m).

    Parameters
    ----------
    sampler : Sampler
    arm :
        Any arm with ``n`` and optional ``q_min``, ``q_max``.
    samples : int
        Requested size of the whole sequence (the grid rounds it down, see :func:`sample_count`).
    seed : int
        Seed of the uniform draws and of the Sobol' scrambling.
    start, stop : int
        The slice of the sequence to produce.
    """
    sampler, seed = as_sampler(sampler), count(seed, "seed", 0)
    lo, hi = joint_box(arm)
    n = arm.n
    total = sample_count(sampler, samples, n)
    start, stop = count(start, "start", 0), count(stop, "stop", 0)
    if not start <= stop <= total:
        raise InputError(f"start and stop must satisfy 0 <= start <= stop <= {total} (the sequence's size), "
                         f"got {start}, {stop}")
    size = stop - start
    if size == 0:
        return np.empty((0, n))
    if sampler is Sampler.UNIFORM:
        # One generator per chunk, keyed by the chunk's first index: independent of chunking order.
        rng = np.random.default_rng([int(seed), int(start)])
        return lo + (hi - lo) * rng.random((size, n))
    if sampler is Sampler.SOBOL:
        engine = qmc.Sobol(d=n, scramble=True, seed=int(seed))
        if start:
            engine.fast_forward(start)
        # Draws of a power of 2 (or after a fast-forward) keep scipy's balance warning quiet.
        draw = 1 << max(size - 1, 0).bit_length() if not start else size
        return qmc.scale(engine.random(draw)[:size], lo, hi)
    k = grid_size(samples, n)
    index = np.unravel_index(np.arange(start, stop), (k,) * n)
    steps = np.linspace(0.0, 1.0, k)
    t = np.stack([steps[i] for i in index], axis=1)
    return lo * (1.0 - t) + hi * t  # exact at both ends, unlike lo + (hi - lo) t
