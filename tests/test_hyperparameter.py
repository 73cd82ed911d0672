import numpy as np
import optuna
import pytest

from arlo_dag import Categorical, HyperParameterError, Integer, Real


def test_real_validation_names_the_parameter():
    with pytest.raises(HyperParameterError, match="lr.*reversed"):
        Real(hp_name="lr", current_actual_value=0.1, obj_name="x", range_of_values=[1.0, 0.0])
    with pytest.raises(HyperParameterError, match="lr.*outside"):
        Real(hp_name="lr", current_actual_value=2.0, obj_name="x", range_of_values=[0.0, 1.0])
    with pytest.raises(ValueError):  # also a builtin ValueError
        Real(hp_name="lr", current_actual_value=0.5, obj_name="x", to_mutate=True)


def test_real_perturbation_stays_in_window_and_range():
    hp = Real(hp_name="lr", current_actual_value=0.5, obj_name="x", range_of_values=[0.0, 0.55], to_mutate=True)
    rng = np.random.default_rng(0)
    for _ in range(200):
        hp.current_actual_value = 0.5
        hp.mutate(first_mutation=False, rng=rng)
        assert 0.4 <= hp.current_actual_value <= 0.55
    seen = []
    for _ in range(200):
        hp.mutate(first_mutation=True, rng=rng)
        seen.append(hp.current_actual_value)
    assert min(seen) < 0.1  # first mutation spans the whole range


def test_integer_mutation_is_integer_and_clipped():
    hp = Integer(hp_name="n", current_actual_value=10, obj_name="x", range_of_values=[1, 11], to_mutate=True)
    rng = np.random.default_rng(1)
    values = set()
    for _ in range(100):
        hp.current_actual_value = 10
        hp.mutate(first_mutation=False, rng=rng)
        assert isinstance(hp.current_actual_value, int)
        values.add(hp.current_actual_value)
    assert values <= set(range(8, 12)) and len(values) > 1


def test_mutation_type_mutation_uses_whole_range():
    hp = Real(hp_name="g", current_actual_value=0.5, obj_name="x", range_of_values=[0.0, 10.0],
              type_of_mutation="mutation", to_mutate=True)
    rng = np.random.default_rng(2)
    vals = []
    for _ in range(100):
        hp.current_actual_value = 0.5
        hp.mutate(first_mutation=False, rng=rng)
        vals.append(hp.current_actual_value)
    assert max(vals) > 2.0


def test_categorical_and_not_mutable():
    class Net:  # a class value, as users pass networks
        pass

    hp = Categorical(hp_name="net", current_actual_value=Net, obj_name="x", possible_values=[Net, int], to_mutate=True)
    hp.mutate(first_mutation=False, rng=np.random.default_rng(0))
    assert hp.current_actual_value in (Net, int)
    with pytest.raises(HyperParameterError, match="not in 'possible_values'"):
        Categorical(hp_name="c", current_actual_value=3, obj_name="x", possible_values=[1, 2])
    fixed = Integer(hp_name="n", current_actual_value=3, obj_name="x")
    with pytest.raises(HyperParameterError, match="to_mutate"):
        fixed.mutate(first_mutation=True)


def test_optuna_distributions():
    r = Real(hp_name="lr", current_actual_value=0.1, obj_name="x", range_of_values=[1e-3, 1.0], log=True)
    assert isinstance(r.to_optuna_distribution(), optuna.distributions.FloatDistribution)
    c = Categorical(hp_name="c", current_actual_value=dict, obj_name="x", possible_values=[dict, list])
    dist = c.to_optuna_distribution()
    assert dist.choices == (0, 1) and c.value_from_optuna(1) is list
