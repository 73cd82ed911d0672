"""Model generation blocks as ARLO scripts use them (tiny budgets): Real / Integer holding None, SAC and DDPG
learning with ARLO-style None defaults, partial algo_params merged into the defaults, FQI building its
eps-greedy policy, full_block_instantiation(info_MDP), and an offline block's own learn(train_data=...)."""

import numpy as np
import pytest
from sklearn.ensemble import ExtraTreesRegressor

import stages
from arlo_dag import Categorical, Integer, OfflineRLPipeline, Real
from arlo_dag.core.errors import ArloError
from tests.helpers.toys import metric


def car_data(n=200, seed=0):
    env = stages.BaseCarOnHill(obj_name="car", verbosity=0)
    gen = stages.DataGenerationRandomUniformPolicy(metric(), "gen", verbosity=0, algo_params={
        "n_samples": Integer(hp_name="n_samples", current_actual_value=n, obj_name="ns")})
    return gen.learn(env=env, store=False).train_data, env


def small_trees(n_iterations=2):
    return {"approximator": Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor, obj_name="a"),
            "n_iterations": Integer(hp_name="n_iterations", current_actual_value=n_iterations, obj_name="it"),
            "n_estimators": Integer(hp_name="n_estimators", current_actual_value=5, obj_name="ne")}


# -- Real / Integer holding None, as in the ARLO reference ----------------------------------------------------------

def test_real_and_integer_accept_none_and_mutate_from_the_whole_range():
    assert Real(hp_name="target_entropy", current_actual_value=None, obj_name="te").current_actual_value is None
    n = Integer(hp_name="n_steps", current_actual_value=None, obj_name="ns", range_of_values=[3, 4], to_mutate=True)
    assert n.current_actual_value is None
    n.mutate(first_mutation=False)  # no perturbation window around None: the whole range
    assert n.current_actual_value in (3, 4)
    assert Integer(hp_name="k", current_actual_value=2, obj_name="k").with_value(None).current_actual_value is None
    with pytest.raises(ArloError, match="'k'.*number"):
        Integer(hp_name="k", current_actual_value="two", obj_name="k")


@pytest.mark.parametrize("cls", [stages.ModelGenerationMushroomOnlineSAC, stages.ModelGenerationMushroomOnlineDDPG])
def test_sac_and_ddpg_learn_with_reference_style_none_defaults(cls):
    def hp(kind, name, value):
        return kind(hp_name=name, current_actual_value=value, obj_name=f"{name}_x")

    params = {"n_epochs": hp(Integer, "n_epochs", 1), "n_steps": hp(Integer, "n_steps", None),
              "n_steps_per_fit": hp(Integer, "n_steps_per_fit", None), "n_episodes": hp(Integer, "n_episodes", 2),
              "n_episodes_per_fit": hp(Integer, "n_episodes_per_fit", 1),
              "initial_replay_size": hp(Integer, "initial_replay_size", 20), "batch_size": hp(Integer, "batch_size", 8)}
    if cls is stages.ModelGenerationMushroomOnlineSAC:
        params["target_entropy"] = hp(Real, "target_entropy", None)
    block = cls(eval_metric=metric(2), obj_name="ac", algo_params=params, verbosity=0)
    assert block.algo_params["n_steps"].current_actual_value is None
    out = block.learn(env=stages.LQG("lqg", horizon=10, verbosity=0), store=False)
    assert out.policy is not None and np.isfinite(out.policy_eval["eval_mean"])
    assert block.algo_params["n_episodes"].current_actual_value == 2


# -- partial algo_params merge into the defaults; FQI builds its eps-greedy policy ---------------------------

@pytest.mark.parametrize("cls", [stages.ModelGenerationMushroomOfflineFQI, stages.ModelGenerationMushroomOfflineDoubleFQI])
def test_fqi_without_policy_builds_eps_greedy_and_learns(cls):
    from mushroom_rl.policy import EpsGreedy

    block = cls(eval_metric=metric(), obj_name="fqi", algo_params=small_trees(), verbosity=0)
    assert isinstance(block.algo_params["policy"].current_actual_value, EpsGreedy)
    assert block.algo_params["n_iterations"].current_actual_value == 2  # the given value is kept
    # another regressor than XGBoost: XGBoost's own defaults are not merged (they would reach ExtraTrees)
    assert "colsample_bytree" not in block.algo_params and "subsample" not in block.algo_params
    data, env = car_data()
    out = block.learn(train_data=data, env=env, store=False)
    assert out.policy is not None and np.isfinite(out.policy_eval["eval_mean"])


def test_partial_algo_params_keep_the_other_defaults_offline():
    fqi = stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", verbosity=0, algo_params={
        "n_iterations": Integer(hp_name="n_iterations", current_actual_value=4, obj_name="it")})
    assert fqi.algo_params["n_iterations"].current_actual_value == 4
    assert fqi.algo_params["n_estimators"].current_actual_value == 300  # XGBoost's defaults kept
    assert set(fqi.default_algo_params()) <= set(fqi.algo_params)
    lspi = stages.ModelGenerationMushroomOfflineLSPI(metric(), "lspi", verbosity=0, algo_params={
        "n_basis_per_dim": Integer(hp_name="n_basis_per_dim", current_actual_value=2, obj_name="nb")})
    assert set(lspi.algo_params) == set(lspi.default_algo_params())
    assert lspi.algo_params["n_basis_per_dim"].current_actual_value == 2
    # set_params (what a tuner calls) merges the same way
    fqi.set_params({"n_iterations": Integer(hp_name="n_iterations", current_actual_value=7, obj_name="it")})
    assert fqi.algo_params["n_iterations"].current_actual_value == 7 and "policy" in fqi.algo_params


# -- full_block_instantiation(info_MDP) of online and offline blocks ------------------------------------------

@pytest.mark.parametrize("cls", [stages.ModelGenerationMushroomOfflineFQI, stages.ModelGenerationMushroomOnlineSAC])
def test_full_block_instantiation(cls):
    block = cls(eval_metric=metric(), obj_name="mg", verbosity=0)
    assert block.fully_instantiated is False and block.info_MDP is None
    info = stages.BaseCarOnHill(obj_name="car", verbosity=0).info
    assert block.full_block_instantiation(info) is True
    assert block.fully_instantiated is True and block.info_MDP is info
    assert set(block.default_algo_params()) <= set(block.algo_params)
    with pytest.raises(ArloError, match="'mg'.*'info_MDP'"):
        block.full_block_instantiation("not an MDPInfo")


def test_full_block_instantiation_refuses_data_of_another_mdp():
    fqi = stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", algo_params=small_trees(), verbosity=0)
    fqi.full_block_instantiation(stages.BaseGridWorld(height=3, width=3, goal=(2, 2), obj_name="gw", verbosity=0).info)
    data, _ = car_data(50)
    with pytest.raises(ArloError, match="'fqi'.*observation_space"):
        fqi.learn(train_data=data, store=False)


# -- an offline block's own learn(train_data=...) fits and returns the policy --------------------------------

@pytest.mark.slow
def test_offline_block_learn_on_data_alone_returns_the_policy():
    data, env = car_data()
    fqi = stages.ModelGenerationMushroomOfflineFQI(metric(), "fqi", algo_params=small_trees(), verbosity=0)
    out = fqi.learn(train_data=data, store=False)
    assert out.policy is not None and out.policy_eval is None  # nothing to evaluate on: no error either
    actions = out.policy.draw_action(data.get_states()[0])
    assert int(np.ravel(actions)[0]) in (0, 1)
    # with an env the metric evaluates as before
    assert fqi.learn(train_data=data, env=env, store=False).policy_eval is not None
    # inside a pipeline too: the last block is evaluated by the pipeline on its env
    pipe = OfflineRLPipeline([fqi], eval_metric=metric(), obj_name="p", verbosity=0)
    assert pipe.learn(train_data=data, env=env, store=False, progress=False).policy_eval is not None
