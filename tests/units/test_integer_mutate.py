"""Integer.mutate on small values: small integers can change, the window rounds outward and stays in range."""

import numpy as np
import pytest

from arlo_dag import (
    Integer,
)


# -- Integer.mutate -------------------------------------------------------------------------------------
def test_small_integers_can_mutate():
    small = Integer(hp_name="k", current_actual_value=3, obj_name="k", to_mutate=True, range_of_values=[1, 10])
    seen = set()
    rng = np.random.default_rng(0)
    for _ in range(30):
        small.current_actual_value = 3
        small.mutate(first_mutation=False, rng=rng)
        assert 2 <= small.current_actual_value <= 4  # [0.8*3, 1.2*3] rounded outward
        seen.add(small.current_actual_value)
    assert len(seen) >= 2
    # from 3, repeatedly (the chain the compat test uses)
    chain = Integer(hp_name="k", current_actual_value=3, obj_name="k", to_mutate=True, range_of_values=[1, 10])
    values = set()
    for _ in range(30):
        chain.mutate(first_mutation=False)
        values.add(chain.current_actual_value)
    assert len(values) >= 2 and all(1 <= v <= 10 for v in values)


@pytest.mark.parametrize("value, low, high, allowed", [
    (0, 0, 5, {0, 1}),          # a window [0, 0]: widened by one within the range
    (1, 1, 10, {1, 2}),         # [0.8, 1.2] -> [0, 2] clipped to [1, 2]
    (10, 1, 10, {8, 9, 10}),    # [8, 12] clipped to the range
    (100, 1, 1000, set(range(80, 121))),
    (-3, -10, 0, {-4, -3, -2}),
    (5, 5, 5, {5}),             # a one-value range: nothing else to draw
])
def test_integer_mutation_window_rounds_outward_and_stays_in_range(value, low, high, allowed):
    hp = Integer(hp_name="n", current_actual_value=value, obj_name="n", to_mutate=True, range_of_values=[low, high])
    rng = np.random.default_rng(1)
    drawn = set()
    for _ in range(200):
        hp.current_actual_value = value
        hp.mutate(first_mutation=False, rng=rng)
        drawn.add(hp.current_actual_value)
    assert drawn <= allowed
    assert len(allowed) == 1 or len(drawn) > 1  # it can move whenever the range allows
