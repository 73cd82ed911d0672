"""Hyper-parameters (Real, Integer, Categorical): validation naming the parameter, mutation, value objects
(comparable, JSON round trip, pickling) and their Optuna suggestions."""

import json
import pickle

import numpy as np
import optuna
import pytest

from arlo_dag import Categorical, HyperParameter, HyperParameterError, Integer, Real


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


# -- value objects: no Logger or PRNG, comparable, JSON round trip ---------------------------------
def test_no_logger_or_generator_of_their_own():
    hp = Real(hp_name="lr", current_actual_value=0.1, obj_name="x", range_of_values=[0.0, 1.0], to_mutate=True,
              seeder=5, log_mode="both", checkpoint_log_path=None, verbosity=0, n_jobs=2, job_type="thread")
    assert not hasattr(hp, "logger") and not hasattr(hp, "local_prng")
    assert not any(isinstance(v, np.random.Generator) for v in vars(hp).values())
    assert hp.seeder == 5 and hp.obj_name == "x"


def test_unit_arguments_are_still_validated_by_name():
    with pytest.raises(ValueError, match="seeder"):
        Integer(hp_name="n", current_actual_value=1, obj_name="x", seeder=-1)
    with pytest.raises(ValueError, match="verbosity"):
        Integer(hp_name="n", current_actual_value=1, obj_name="x", verbosity=7)
    with pytest.raises(ValueError, match="job_type"):
        Categorical(hp_name="c", current_actual_value=1, obj_name="x", job_type="gpu")
    with pytest.raises(HyperParameterError, match="type_of_mutation"):
        Real(hp_name="g", current_actual_value=0.1, obj_name="x", type_of_mutation="jump")
    with pytest.raises(HyperParameterError, match="'log' must be a bool"):
        Real(hp_name="g", current_actual_value=0.1, obj_name="x", range_of_values=[0.01, 1.0], log="yes")
    with pytest.raises(HyperParameterError, match="Integer must hold integers"):
        Integer(hp_name="n", current_actual_value=1, obj_name="x", range_of_values=[0.5, 3])
    with pytest.raises(HyperParameterError, match="possible_values' must be a list"):
        Categorical(hp_name="c", current_actual_value="a", obj_name="x", possible_values="abc")


def test_mutate_without_rng_derives_reproducible_independent_draws():
    def draws(seeder, name="lr", n=5):
        hp = Real(hp_name=name, current_actual_value=0.5, obj_name="x", range_of_values=[0.0, 1.0],
                  to_mutate=True, type_of_mutation="mutation", seeder=seeder)
        out = []
        for _ in range(n):
            hp.mutate(first_mutation=False)
            out.append(hp.current_actual_value)
        return out

    assert draws(3) == draws(3)  # the same calls give the same values
    assert len(set(draws(3))) == 5  # repeated calls differ
    assert draws(3) != draws(4)  # the seeder matters
    assert draws(3, "lr") != draws(3, "gamma")  # two hyper-parameters with one seeder are not in lockstep
    hp = Real(hp_name="lr", current_actual_value=0.5, obj_name="x", range_of_values=[0.0, 1.0], to_mutate=True,
              type_of_mutation="mutation", seeder=3)
    hp.mutate(first_mutation=False)
    first = hp.current_actual_value
    hp.set_local_prng(3)  # the reference's reseeding restarts the draws
    hp.mutate(first_mutation=False)
    assert hp.current_actual_value == first


def test_mutate_takes_a_generator_or_an_int_seed():
    a = Integer(hp_name="n", current_actual_value=5, obj_name="x", range_of_values=[0, 1000], to_mutate=True)
    b = Integer(hp_name="n", current_actual_value=5, obj_name="x", range_of_values=[0, 1000], to_mutate=True)
    a.mutate(first_mutation=True, rng=np.random.default_rng(11))
    b.mutate(first_mutation=True, rng=11)
    assert a.current_actual_value == b.current_actual_value
    assert a._n_draws == 0  # a given rng leaves the derived draws alone
    with pytest.raises(ValueError, match="rng"):
        a.mutate(first_mutation=True, rng=-3)


def test_equality_is_the_definition_and_the_value():
    def lr(**kw):
        args = dict(hp_name="lr", current_actual_value=0.1, obj_name="a", range_of_values=[0.0, 1.0], to_mutate=True)
        return Real(**{**args, **kw})

    assert lr() == lr(obj_name="b", seeder=9, verbosity=0)  # labels and plumbing are not compared
    assert hash(lr()) == hash(lr(obj_name="b"))
    assert lr() != lr(current_actual_value=0.2)
    assert lr() != lr(range_of_values=[0.0, 2.0])
    assert lr() != lr(type_of_mutation="mutation")
    assert lr() != Integer(hp_name="lr", current_actual_value=0, obj_name="a", range_of_values=[0, 1], to_mutate=True)
    hp = lr()
    before = hash(hp)
    hp.mutate(first_mutation=True)
    assert hash(hp) == before  # the hash covers the definition only: safe in a set while mutated
    assert len({lr(), lr(obj_name="z")}) == 1
    arr = np.arange(3)
    c1 = Categorical(hp_name="c", current_actual_value=arr, obj_name="x", possible_values=[arr, None])
    other = arr.copy()
    c2 = Categorical(hp_name="c", current_actual_value=other, obj_name="x", possible_values=[other, None])
    assert c1 == c1 and c1 != c2  # arrays: only the same object (no elementwise '==' error)
    assert Categorical(hp_name="c", current_actual_value=1, obj_name="x", possible_values=[1, True]) != \
        Categorical(hp_name="c", current_actual_value=True, obj_name="x", possible_values=[1, True])


def test_json_round_trip_of_plain_values_tuples_and_importable_classes():
    from mushroom_rl.policy import EpsGreedy
    from sklearn.ensemble import ExtraTreesRegressor

    hps = [Real(hp_name="lr", current_actual_value=1e-3, obj_name="lr_o", range_of_values=[1e-5, 1e-1],
                to_mutate=True, log=True, seeder=7, type_of_mutation="mutation"),
           Integer(hp_name="n", current_actual_value=None, obj_name="n_o", range_of_values=[1, 9], to_mutate=True),
           Integer(hp_name="fixed", current_actual_value=3, obj_name="f"),
           Categorical(hp_name="net", current_actual_value=(64, 64), obj_name="net_o",
                       possible_values=[(32,), (64, 64), [8], {"a": 1}, {"__tuple__": 2}, None, float("inf")],
                       to_mutate=True),
           Categorical(hp_name="reg", current_actual_value=ExtraTreesRegressor, obj_name="r",
                       possible_values=[ExtraTreesRegressor, EpsGreedy, np.tanh], to_mutate=True)]
    for hp in hps:
        hp.block_owner_flag = 2
        hp.mutate(first_mutation=True) if hp.to_mutate else None
        text = hp.to_json()
        back = type(hp).from_json(text)
        assert type(back) is type(hp) and back == hp, text
        assert back.obj_name == hp.obj_name and back.seeder == hp.seeder and back.block_owner_flag == 2
        assert json.loads(text) == hp.to_dict()
        if hp.to_mutate:  # the draw count travels: the rebuilt one continues the same draws
            hp.mutate(first_mutation=True)
            back.mutate(first_mutation=True)
            assert back == hp
    reg = HyperParameter.from_dict(hps[-1].to_dict())
    assert reg.possible_values[1] is EpsGreedy and reg.current_actual_value in (ExtraTreesRegressor, EpsGreedy, np.tanh)
    assert type(HyperParameter.from_dict(hps[3].to_dict()).possible_values[0]) is tuple


def test_json_refuses_values_without_a_json_form_naming_them():
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter

    class Local:
        pass

    policy = EpsGreedy(epsilon=Parameter(value=0.0))
    for value in (policy, Local, lambda x: x, np.arange(3)):
        hp = Categorical(hp_name="policy", current_actual_value=value, obj_name="p")
        with pytest.raises(HyperParameterError, match="'policy'.*no JSON form"):
            hp.to_json()
    hp = Categorical(hp_name="policy", current_actual_value=policy, obj_name="p")
    assert isinstance(pickle.loads(pickle.dumps(hp)).current_actual_value, EpsGreedy)  # no JSON form, still picklable
    with pytest.raises(HyperParameterError, match="unknown type"):
        HyperParameter.from_dict({"type": "Complex", "hp_name": "z"})
    with pytest.raises(HyperParameterError, match="not JSON"):
        HyperParameter.from_json("{nope")
    with pytest.raises(HyperParameterError, match="cannot import"):
        HyperParameter.from_dict({"type": "Categorical", "hp_name": "c", "obj_name": "c",
                                  "current_actual_value": {"__import__": "no_such_module_x:Thing"}})
    bad = Real(hp_name="lr", current_actual_value=0.5, obj_name="x", range_of_values=[0.0, 1.0]).to_dict()
    bad["current_actual_value"] = 3.0
    with pytest.raises(HyperParameterError, match="outside"):  # validated as when made
        HyperParameter.from_dict(bad)
