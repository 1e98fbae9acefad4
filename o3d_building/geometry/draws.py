"""NumPy's own small random draws without replacement, many at once.

RANSAC-style stages draw hundreds of hypotheses a round, each ``rng.choice(pool, k,
replace=False)`` for a small ``k``: one call each costs microseconds of Python, and the calls
were a large part of the walls' and the roof's time. `random_subsets` makes the very same draws,
leaving the generator in the very same state, with array operations.

NumPy (`numpy.random.Generator.choice`) draws such a subset by Floyd's algorithm, then shuffles
it; each of those ``2 k - 1`` integers is bounded by Lemire's method from one 32-bit word of the
generator, and PCG64 hands out the two halves of each 64-bit output in turn. The words for all
the subsets come from one call here. Where a word would be rejected (Lemire's method then draws
another: a chance of about the pool's size in 2^32 a word), where the generator is not a PCG64
holding no half word, or where the words are odd in number, the calls themselves are made.
`tests/test_draws.py` holds the result to NumPy's calls.
"""

from __future__ import annotations

import numpy as np

__all__ = ["random_subsets", "lemire_bounded"]


def random_subsets(rng: np.random.Generator, pool: np.ndarray, size: int, count: int) -> np.ndarray:
    """(count, size): ``count`` draws of ``rng.choice(pool, size, replace=False)``, the same
    draws, and ``rng`` left where those calls leave it.

    Parameters
    ----------
    rng : numpy Generator
    pool : (P,) array
        What is drawn from (P > ``size``).
    size : int
        Entries a draw, at least 2.
    count : int
        Draws.
    """
    bitgen, pop = rng.bit_generator, len(pool)
    state = bitgen.state
    if (not isinstance(bitgen, np.random.PCG64) or state["has_uint32"] or size < 2 or pop <= size
            or ((2 * size - 1) * count) % 2):
        return _calls(rng, pool, size, count)
    words = rng.integers(0, 2**32, size=(count, 2 * size - 1), dtype=np.uint64)
    # Floyd's draws are bounded by pop - size + 1 ... pop, the shuffle's by size ... 2.
    bounds = np.r_[np.arange(pop - size + 1, pop + 1), np.arange(size, 1, -1)].astype(np.uint64)
    values, rejected = lemire_bounded(words, bounds)
    if rejected.any():
        bitgen.state = state
        return _calls(rng, pool, size, count)
    chosen = np.empty((count, size), dtype=np.int64)
    for t in range(size):
        # Floyd: a draw that repeats an earlier pick takes its own upper index instead.
        value = values[t].astype(np.int64)
        repeat = np.any(chosen[:, :t] == value[:, None], axis=1) if t else np.zeros(count, dtype=bool)
        chosen[:, t] = np.where(repeat, pop - size + t, value)
    rows = np.arange(count)
    for i, swap in zip(range(size - 1, 0, -1), values[size:]):
        # The shuffle: entry i trades places with entry ``swap`` (at most i).
        swap = swap.astype(np.int64)
        held = chosen[rows, swap].copy()
        chosen[rows, swap] = chosen[:, i]
        chosen[:, i] = held
    return np.asarray(pool)[chosen]


def lemire_bounded(words: np.ndarray, sizes: np.ndarray) -> tuple[list, np.ndarray]:
    """Lemire's bounded integers as NumPy draws them: per column k of ``words`` ((M, K) uint64,
    32-bit words), integers in [0, ``sizes[k]``) ((K,) uint64), as a list of K (M,) arrays; and
    (M,) whether any word of a row would have been rejected (NumPy draws another then)."""
    products = words * sizes
    leftover = products & np.uint64(0xFFFFFFFF)
    threshold = (np.uint64(2**32) - sizes) % sizes
    return list((products >> np.uint64(32)).T), np.any(leftover < threshold, axis=1)


def _calls(rng, pool, size: int, count: int) -> np.ndarray:
    return np.array([rng.choice(pool, size, replace=False) for _ in range(count)]).reshape(count, size)
