"""The unit arguments (seeder, verbosity, n_jobs, ...) in one place: round trip and overrides, the check that
names a bad one, wrappers recording the defaults, blocks and policies forwarding them."""

import pytest

from arlo_dag import ArloTypeError, ArloValueError, BasePolicy, BaseRewardWrapper, DiscountedReward, EnvSpec
from arlo_dag.core.unit import UNIT_DEFAULTS, AbstractUnit, check_unit_args, unit_args_from
from stages import BaseCarOnHill, DataPreparationIdentity, ModelGenerationMushroomOfflineFQI


def test_unit_args_round_trip_and_overrides():
    unit = AbstractUnit(obj_name="u", seeder=4, verbosity=1, n_jobs=2, job_type="thread")
    assert unit.unit_args() == {**UNIT_DEFAULTS, "seeder": 4, "verbosity": 1, "n_jobs": 2, "job_type": "thread"}
    assert AbstractUnit(obj_name="v", **unit.unit_args(seeder=9)).seeder == 9
    with pytest.raises(ArloTypeError, match="not unit arguments"):
        unit.unit_args(verbosityy=0)


@pytest.mark.parametrize("bad, match", [({"seeder": -1}, "seeder"), ({"n_jobs": 0}, "n_jobs"),
                                        ({"job_type": "gpu"}, "job_type"), ({"log_mode": "radio"}, "log_mode"),
                                        ({"verbosity": 9}, "verbosity")])
def test_check_unit_args_names_the_bad_argument(bad, match):
    with pytest.raises(ArloValueError, match=match):
        check_unit_args("u", **bad)
    with pytest.raises(ArloValueError, match=match):
        AbstractUnit(obj_name="u", **bad)
    with pytest.raises(ArloTypeError, match="checkpoint_log_path"):
        check_unit_args("u", checkpoint_log_path=3)


class _Scale(BaseRewardWrapper):
    """A wrapper that takes the unit arguments as **unit_args (through BaseWrapper)."""

    def __init__(self, env, factor=2.0, obj_name=None, seeder=2, **unit_args):
        super().__init__(env=env, obj_name=obj_name, seeder=seeder, **unit_args)
        self.factor = factor

    def reward(self, reward):
        return self.factor * reward


def test_a_unit_args_wrapper_records_the_defaults_so_spelt_out_defaults_share_a_recipe():
    inner = BaseCarOnHill(obj_name="car")
    plain = _Scale(env=inner).recipe_spec()
    spelt = _Scale(env=inner, n_jobs=1, job_type="process", verbosity=3).recipe_spec()
    assert plain.kwargs["n_jobs"] == 1 and plain.kwargs["job_type"] == "process"
    assert plain.fingerprint() == spelt.fingerprint()
    assert _Scale(env=inner, n_jobs=2).recipe_spec().fingerprint() != plain.fingerprint()  # n_jobs is hashed
    assert EnvSpec(_Scale, {"env": inner.recipe_spec()}).fingerprint() == EnvSpec(
        _Scale, {"env": inner.recipe_spec(), "seeder": 2, "job_type": "process"}).fingerprint()
    built = plain.build(seed=3)
    assert isinstance(built, _Scale) and built.factor == 2.0 and built.verbosity == 3
    with pytest.raises(TypeError, match="verbositty"):  # a misspelt unit argument is refused by name
        _Scale(env=inner, verbositty=0)


def test_blocks_and_policies_forward_the_unit_arguments():
    block = ModelGenerationMushroomOfflineFQI(eval_metric=DiscountedReward(obj_name="m", n_episodes=1),
                                              obj_name="fqi", seeder=5, verbosity=1, n_jobs=2, job_type="thread",
                                              log_mode="console", checkpoint_log_path=None)
    assert (block.seeder, block.verbosity, block.n_jobs, block.job_type) == (5, 1, 2, "thread")
    policy = block.construct_policy(policy=object.__new__(_Drawer), regressor_type="action_regressor")
    assert policy.unit_args() == block.unit_args() and policy.obj_name == "fqi_policy"
    with pytest.raises(ArloValueError, match="n_jobs"):
        BasePolicy(policy=_Drawer(), regressor_type="action_regressor", n_jobs=0)
    with pytest.raises(ArloValueError, match="job_type"):
        DataPreparationIdentity(eval_metric=DiscountedReward(obj_name="m", n_episodes=1), obj_name="d",
                                job_type="gpu")


class _Drawer:
    def draw_action(self, state):
        return 0


def test_unit_args_from_picks_the_unit_arguments_by_name():
    ns = {"obj_name": "e", **UNIT_DEFAULTS, "gamma": 0.9, "self": None}
    assert unit_args_from(ns) == {"obj_name": "e", **UNIT_DEFAULTS}
    with pytest.raises(ArloTypeError, match="verbosity"):
        unit_args_from({k: v for k, v in ns.items() if k != "verbosity"})
    env = BaseCarOnHill(obj_name="car", seeder=7, verbosity=0, n_jobs=3)  # a documented signature, passed on
    assert (env.seeder, env.verbosity, env.n_jobs, env.gamma) == (7, 0, 3, 0.95)
