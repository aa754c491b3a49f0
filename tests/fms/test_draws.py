"""``fms.plant.draws``: the compiled AGV processes' draws are ``fms.streams``' numbers."""

from __future__ import annotations

import itertools

import numpy as np

from fms.plant.draws import exponential_draws, normal_draws
from fms.streams import BATCH, exponentials, standard_normals


def test_draws_give_the_streams_numbers_across_batches() -> None:
    n = 2 * BATCH + 3  # three batches, the last one begun
    for draws, stream in (
        (normal_draws(np.random.default_rng(7)), standard_normals(np.random.default_rng(7))),
        (exponential_draws(np.random.default_rng(7)), exponentials(np.random.default_rng(7))),
    ):
        taken = [draws.take() for _ in range(n)]
        assert taken == list(itertools.islice(stream, n))


def test_a_batch_is_made_only_when_the_last_is_used_up() -> None:
    rng = np.random.default_rng(3)
    draws = normal_draws(rng)
    state = rng.bit_generator.state
    assert rng.bit_generator.state == state  # nothing drawn before the first take
    first = draws.take()
    after_one = rng.bit_generator.state
    assert after_one != state
    for _ in range(BATCH - 1):
        draws.take()
    assert rng.bit_generator.state == after_one  # still the first batch
    assert first == np.random.default_rng(3).standard_normal(BATCH)[0]
    assert next(iter(draws)) == np.random.default_rng(3).standard_normal(2 * BATCH)[BATCH]
