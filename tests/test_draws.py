import numpy as np
import pytest

from o3d_building.geometry.draws import lemire_bounded, random_subsets


@pytest.mark.parametrize("size", [2, 3, 4])
def test_random_subsets_are_numpys_own_draws_and_leave_the_generator_where_they_do(size):
    for seed in range(40):
        for pop in (size + 1, size + 2, 7, 50, 333, 4000):
            pool = np.arange(pop) * 3 + 5
            drawn, made = np.random.default_rng(seed), np.random.default_rng(seed)
            expected = np.array([drawn.choice(pool, size, replace=False) for _ in range(200)])
            assert np.array_equal(random_subsets(made, pool, size, 200), expected)
            assert drawn.integers(1 << 40) == made.integers(1 << 40)


def test_a_generator_holding_half_a_word_or_an_odd_word_count_makes_numpys_calls():
    for size, count in ((2, 200), (2, 7), (3, 7)):
        drawn, made = np.random.default_rng(3), np.random.default_rng(3)
        for rng in (drawn, made):
            state = rng.bit_generator.state
            rng.bit_generator.state = {**state, "has_uint32": 1, "uinteger": 12345}
        expected = np.array([drawn.choice(np.arange(40), size, replace=False) for _ in range(count)])
        assert np.array_equal(random_subsets(made, np.arange(40), size, count), expected)
        assert drawn.integers(1 << 40) == made.integers(1 << 40)


def test_lemire_bounded_rejects_the_words_numpy_rejects():
    size = np.uint64(2**31 + 1)  # the threshold, (2^32 - size) % size, is 2^31 - 1
    words = np.array([[0], [1], [2**32 - 1]], dtype=np.uint64)
    (values,), rejected = lemire_bounded(words, np.array([size]))
    # Leftovers (the products' low words) 0, 2^31 + 1 and 2^31 - 1: only the first is below it.
    assert rejected.tolist() == [True, False, False]
    assert values.tolist() == [0, 0, 2**31]
