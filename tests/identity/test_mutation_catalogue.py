"""The mutation catalogue: one change at a time, and what the cache must do about it.

Each case runs a small pipeline, applies one change, and runs again:

- after a change that alters an output, that stage and everything downstream of it miss, and the
  result equals a run with no cache at all;
- after a neutral change (verbosity, log mode, the order of dict keys, a comment, a docstring),
  every stage hits.

The pipeline is CarOnHill -> random data -> a user block (``Shift``, defined here or in a module
written to a temporary folder for the code-edit cases) and, where an estimator matters, a tiny FQI
and its evaluation.
"""

import collections
import copy
import dataclasses
import functools
import importlib
import io
import re
import sys
import textwrap

import numpy as np
import pytest

from arlo_dag import (
    BlockOutput,
    Capabilities,
    DataPreparation,
    DiscountedReward,
    Integer,
    OfflineRLPipeline,
    Real,
    stage,
)
from arlo_dag.units.hyperparameter import Categorical

N_SAMPLES = 120


# -- a user block whose output depends on one arbitrary value -------------------------------------------
def scalar_of(value):
    """A float that changes whenever ``value`` does (what the Shift stage adds to the rewards)."""
    for convert in (_scalar_of_model_or_generator, _scalar_of_container, _scalar_of_object):
        scalar = convert(value)
        if scalar is not None:
            return scalar
    return float(value)


def _scalar_of_model_or_generator(value):
    """A torch module's weights, a callable's values on 0, 1, 2, a generator's next draw; else None."""
    if hasattr(value, "state_dict"):
        return float(sum(float(t.sum()) for t in value.state_dict().values()))
    if callable(value) and not isinstance(value, type):
        return float(np.sum(value(np.arange(3.0))))
    if isinstance(value, np.random.Generator):
        return float(copy.deepcopy(value).random())
    if isinstance(value, np.random.RandomState):
        return float(copy.deepcopy(value).random_sample())
    return None


def _scalar_of_container(value):
    """The sum of a collection, dict, array or bytes; a pattern's length and flags; a complex's parts; else None."""
    if isinstance(value, (set, frozenset, list, tuple)):
        return float(sum(value))
    if isinstance(value, dict):
        return float(sum(value.values()))
    if isinstance(value, np.ndarray):
        return float(value.sum())
    if isinstance(value, re.Pattern):
        return float(len(value.pattern) + value.flags)
    if isinstance(value, bytes):
        return float(sum(value))
    if isinstance(value, complex):
        return value.real + value.imag
    return None


def _scalar_of_object(value):
    """The sum of a pandas or tensor-like value, a dataclass's or slotted object's fields; a class's
    ``amount()``; else None."""
    if hasattr(value, "to_numpy"):  # pandas
        return float(value.to_numpy().sum())
    if hasattr(value, "numpy"):
        return float(value.numpy().sum())
    if dataclasses.is_dataclass(value):
        return float(sum(dataclasses.astuple(value)))
    if hasattr(value, "__slots__"):
        return float(sum(getattr(value, s) for s in value.__slots__))
    if isinstance(value, type):
        return float(value().amount())
    return None


@stage(version="1")
def shift_stage(params, data, env, seed):
    """Add ``scalar_of(params['extra'])`` to every reward."""
    shift = scalar_of(params["extra"])
    return BlockOutput(obj_name=params["block_obj_name"], env=env,
                       train_data=data.copy_with(rewards=data.get_rewards() + shift))


class Shift(DataPreparation):
    capabilities = Capabilities(online=False, offline=True)
    stage_function = staticmethod(shift_stage)

    def default_algo_params(self):
        return {"extra": Categorical(hp_name="extra", current_actual_value=0.0, obj_name="extra")}


@dataclasses.dataclass
class Config:
    a: float = 1.0
    b: float = 2.0


class Slotted:
    __slots__ = ("x", "y")

    def __init__(self, x, y):
        self.x, self.y = x, y


class Scaler:
    def __init__(self, k):
        self.k = k

    def apply(self, r):
        return r * self.k


def make_adder(k):
    return lambda r: r + k


# -- running ------------------------------------------------------------------------------------------
def _metric():
    return DiscountedReward(obj_name="dr", n_episodes=1, batch=True, verbosity=0)


def _gen(n_samples=N_SAMPLES, seeder=2, verbosity=0, log_mode="console"):
    from stages import DataGenerationRandomUniformPolicy

    return DataGenerationRandomUniformPolicy(
        eval_metric=_metric(), obj_name="gen", seeder=seeder, verbosity=verbosity, log_mode=log_mode,
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=n_samples, obj_name="ns")})


def shift_pipeline(extra=0.0, block_cls=Shift, **gen_kwargs):
    shift = block_cls(eval_metric=_metric(), obj_name="shift", verbosity=0,
                      algo_params={"extra": Categorical(hp_name="extra", current_actual_value=extra, obj_name="x")})
    return OfflineRLPipeline(list_of_block_objects=[_gen(**gen_kwargs), shift], eval_metric=_metric(),
                             obj_name="catalogue", verbosity=0)


def fqi_pipeline(approximator=None, n_estimators=2, n_episodes=1, verbosity=0):
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter
    from sklearn.ensemble import ExtraTreesRegressor

    from stages import ModelGenerationMushroomOfflineFQI

    metric = DiscountedReward(obj_name="dr", n_episodes=n_episodes, batch=True, verbosity=0)
    fqi = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi", verbosity=verbosity, algo_params={
        "policy": Categorical(hp_name="policy", current_actual_value=EpsGreedy(epsilon=Parameter(value=0)),
                              obj_name="p"),
        "approximator": Categorical(hp_name="approximator",
                                    current_actual_value=approximator or ExtraTreesRegressor, obj_name="a"),
        "n_iterations": Integer(hp_name="n_iterations", current_actual_value=2, obj_name="it"),
        "n_estimators": Integer(hp_name="n_estimators", current_actual_value=n_estimators, obj_name="ne"),
        "random_state": Integer(hp_name="random_state", current_actual_value=0, obj_name="rs")})
    return OfflineRLPipeline(list_of_block_objects=[_gen(), fqi], eval_metric=metric, obj_name="catalogue_fqi",
                             verbosity=verbosity)


@pytest.fixture
def env():
    from stages import BaseCarOnHill

    return BaseCarOnHill(obj_name="car", verbosity=0)


def run(pipeline, env, store):
    out = pipeline.learn(env=env, store=store, progress=False)
    return out, [r.status for r in pipeline.last_run.records]


def result_of(out):
    if out.policy_eval is not None:
        return ("eval", out.policy_eval["eval_mean"])
    return ("rewards", out.train_data.get_rewards().tolist())


def assert_changed(make_before, make_after, env, store, first_miss, fresh_env=None):
    """``make_before()`` then ``make_after()``: stages from ``first_miss`` on miss, and the result
    equals a run of ``make_after()`` with no cache."""
    _, before = run(make_before(), env, store)
    assert all(s == "miss" for s in before)
    out, after = run(make_after(), fresh_env or env, store)
    assert after[:first_miss] == ["hit"] * first_miss, after
    assert after[first_miss:] == ["miss"] * (len(after) - first_miss), after
    uncached, statuses = run(make_after(), fresh_env or env, False)
    assert set(statuses) == {"uncached"}
    assert result_of(out) == result_of(uncached)


def assert_neutral(make_before, make_after, env, store):
    out_before, _ = run(make_before(), env, store)
    out, after = run(make_after(), env, store)
    assert set(after) == {"hit"}, after
    assert result_of(out) == result_of(out_before)


# -- values -----------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_01_stale_partial_is_not_served(env, store):
    from sklearn.ensemble import ExtraTreesRegressor

    assert_changed(lambda: fqi_pipeline(functools.partial(ExtraTreesRegressor, max_depth=1)),
                   lambda: fqi_pipeline(functools.partial(ExtraTreesRegressor, max_depth=None)), env, store, 1)


def test_02_closure_with_another_captured_value(env, store):
    assert_changed(lambda: shift_pipeline(make_adder(1.0)), lambda: shift_pipeline(make_adder(2.0)), env, store, 1)


def test_03_lambda_with_another_constant(env, store):
    assert_changed(lambda: shift_pipeline(lambda r: r * 2), lambda: shift_pipeline(lambda r: r * 3), env, store, 1)


def test_04_bound_method_of_an_object_in_another_state(env, store):
    assert_changed(lambda: shift_pipeline(Scaler(2.0).apply), lambda: shift_pipeline(Scaler(5.0).apply), env,
                   store, 1)


def test_05_array_changed(env, store):
    assert_changed(lambda: shift_pipeline(np.ones(3)), lambda: shift_pipeline(np.full(3, 2.0)), env, store, 1)


def test_06_torch_tensor_values(env, store):
    torch = pytest.importorskip("torch")
    assert_changed(lambda: shift_pipeline(torch.ones(3)), lambda: shift_pipeline(torch.full((3,), 2.0)), env,
                   store, 1)


def test_07_nn_module_weights(env, store):
    torch = pytest.importorskip("torch")

    def net(value):
        m = torch.nn.Linear(2, 1)
        with torch.no_grad():
            m.weight.fill_(value)
            m.bias.fill_(0.0)
        return m

    assert_changed(lambda: shift_pipeline(net(1.0)), lambda: shift_pipeline(net(3.0)), env, store, 1)


def test_08_numpy_generator_state(env, store):
    assert_changed(lambda: shift_pipeline(np.random.default_rng(1)), lambda: shift_pipeline(np.random.default_rng(2)),
                   env, store, 1)


@pytest.mark.slow
def test_09_dataclass_field(env, store):
    assert_changed(lambda: shift_pipeline(Config(1.0, 2.0)), lambda: shift_pipeline(Config(1.0, 7.0)), env, store, 1)


def test_10_slots_object(env, store):
    assert_changed(lambda: shift_pipeline(Slotted(1.0, 2.0)), lambda: shift_pipeline(Slotted(1.0, 4.0)), env,
                   store, 1)


def test_11_set_value(env, store):
    assert_changed(lambda: shift_pipeline({1.0, 2.0}), lambda: shift_pipeline({1.0, 5.0}), env, store, 1)


@pytest.mark.slow
def test_12_upstream_param_changes_everything_downstream(env, store):
    assert_changed(lambda: shift_pipeline(1.0, n_samples=N_SAMPLES), lambda: shift_pipeline(1.0, n_samples=N_SAMPLES + 7),
                   env, store, 0)


@pytest.mark.slow
def test_13_model_param_keeps_the_data(env, store):
    assert_changed(lambda: fqi_pipeline(n_estimators=2), lambda: fqi_pipeline(n_estimators=3), env, store, 1)


@pytest.mark.slow
def test_14_metric_setting_reruns_only_the_evaluation(env, store):
    assert_changed(lambda: fqi_pipeline(n_episodes=1), lambda: fqi_pipeline(n_episodes=2), env, store, 2)


def test_15_seed_of_a_block(env, store):
    assert_changed(lambda: shift_pipeline(1.0, seeder=2), lambda: shift_pipeline(1.0, seeder=3), env, store, 0)


def test_16_stage_version_bump(env, store, monkeypatch):
    _, before = run(shift_pipeline(1.0), env, store)
    monkeypatch.setattr(shift_stage, "__arlo_stage_version__", "2")
    _, after = run(shift_pipeline(1.0), env, store)
    assert after == ["hit", "miss"]


# -- neutral changes ---------------------------------------------------------------------------------------
def test_17_verbosity_is_neutral(env, store):
    assert_neutral(lambda: shift_pipeline(1.0, verbosity=0), lambda: shift_pipeline(1.0, verbosity=3), env, store)


def test_18_log_mode_is_neutral(env, store, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert_neutral(lambda: shift_pipeline(1.0, log_mode="console"), lambda: shift_pipeline(1.0, log_mode="file"),
                   env, store)


def test_19_order_of_algo_params_is_neutral(env, store):
    a = shift_pipeline(1.0)
    b = shift_pipeline(1.0)
    b.list_of_block_objects[1].algo_params = dict(reversed(list(b.list_of_block_objects[1].algo_params.items())))
    _, s1 = run(a, env, store)
    _, s2 = run(b, env, store)
    assert set(s2) == {"hit"}


def test_20_dict_param_key_order_is_part_of_the_key(env, store):
    """A stage that iterates a dict sees its insertion order (``list(d)[0]``, a float sum in order): the
    order is part of the key, and the result equals an uncached run."""
    class FirstKeyShift(Shift):
        stage_function = staticmethod(stage("1")(
            lambda p, d, e, s: shift_stage({**p, "extra": list(p["extra"].values())[0]}, d, e, s)))

    assert_changed(lambda: shift_pipeline({"a": 1.0, "b": 2.0}, block_cls=FirstKeyShift),
                   lambda: shift_pipeline({"b": 2.0, "a": 1.0}, block_cls=FirstKeyShift), env, store, 1)


def test_21_rebuilding_the_same_pipeline_is_neutral(env, store):
    assert_neutral(lambda: fqi_pipeline(), lambda: fqi_pipeline(), env, store)


# -- code edits: a user module edited between two runs ---------------------------------------------------
USER_MODULE = '''
import numpy as np
from arlo_dag import BlockOutput, Capabilities, DataPreparation, stage
from arlo_dag.units.hyperparameter import Categorical
from {base_module} import Base

HIDDEN = {hidden}
CONFIG = {{"scale": {scale}}}


def helper(rewards):
    """{doc}"""
    # {comment}
    return rewards + {helper_offset}


@stage(version="1")
def user_stage(params, data, env, seed):
    from {base_module} import local_helper
    rewards = helper(data.get_rewards()) * CONFIG["scale"] + HIDDEN + Base().amount() + local_helper()
    return BlockOutput(obj_name=params["block_obj_name"], env=env, train_data=data.copy_with(rewards=rewards))


class UserBlock(DataPreparation):
    capabilities = Capabilities(online=False, offline=True)
    stage_function = staticmethod(user_stage)

    def default_algo_params(self):
        return {{"extra": Categorical(hp_name="extra", current_actual_value=0.0, obj_name="extra")}}
'''

BASE_MODULE = '''
class Root:
    def amount(self):
        return {root_amount}


class Base(Root):
    pass


def local_helper():
    return {local_amount}
'''

DEFAULTS = {"hidden": 8, "scale": 1.0, "helper_offset": 0.5, "doc": "Add an offset.", "comment": "offset",
            "root_amount": 1.0, "local_amount": 0.0}


@pytest.fixture
def user_code(tmp_path, monkeypatch):
    """Write the user modules, import them; ``edit(**changes)`` rewrites and reloads them."""
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    monkeypatch.syspath_prepend(str(tmp_path))
    tag = f"u{abs(hash(str(tmp_path))) % 10**8}"
    names = {"user": f"catalogue_user_{tag}", "base": f"catalogue_base_{tag}"}

    def write(**changes):
        values = {**DEFAULTS, **changes}
        (tmp_path / f"{names['base']}.py").write_text(textwrap.dedent(BASE_MODULE.format(**values)))
        (tmp_path / f"{names['user']}.py").write_text(
            textwrap.dedent(USER_MODULE.format(base_module=names["base"], **values)))
        importlib.invalidate_caches()
        mods = []
        for key in ("base", "user"):
            if names[key] in sys.modules:
                mods.append(importlib.reload(sys.modules[names[key]]))
            else:
                mods.append(importlib.import_module(names[key]))
        return mods[1]

    class Code:
        module = write()

        def edit(self, **changes):
            Code.module = write(**changes)
            return Code.module

        def pipeline(self):
            return shift_pipeline(0.0, block_cls=Code.module.UserBlock)

    yield Code()
    for n in names.values():
        sys.modules.pop(n, None)


def _code_case(user_code, env, store, changed=True, **changes):
    out0, before = run(user_code.pipeline(), env, store)
    user_code.edit(**changes)
    out, after = run(user_code.pipeline(), env, store)
    if not changed:
        assert set(after) == {"hit"}, after
        assert result_of(out) == result_of(out0)
        return
    assert after == ["hit", "miss"], after
    uncached, _ = run(user_code.pipeline(), env, False)
    assert result_of(out) == result_of(uncached) != result_of(out0)


def test_22_helper_edit(user_code, env, store):
    _code_case(user_code, env, store, helper_offset=1.5)


@pytest.mark.slow
def test_23_module_constant(user_code, env, store):
    _code_case(user_code, env, store, hidden=64)


def test_24_module_level_dict_value(user_code, env, store):
    _code_case(user_code, env, store, scale=2.0)


def test_25_base_class_method_in_another_module(user_code, env, store):
    _code_case(user_code, env, store, root_amount=3.0)


def test_26_function_local_import(user_code, env, store):
    _code_case(user_code, env, store, local_amount=2.0)


def test_27_comment_edit_is_neutral(user_code, env, store):
    _code_case(user_code, env, store, changed=False, comment="another comment")


def test_28_docstring_edit_is_neutral(user_code, env, store):
    _code_case(user_code, env, store, changed=False, doc="Another docstring.")


def test_29_constant_mutated_in_place_at_run_time(user_code, env, store):
    _, before = run(user_code.pipeline(), env, store)
    user_code.module.CONFIG["scale"] = 4.0  # a notebook user changing a module-level value
    out, after = run(user_code.pipeline(), env, store)
    assert after == ["hit", "miss"]
    uncached, _ = run(user_code.pipeline(), env, False)
    assert result_of(out) == result_of(uncached)


# -- code with no source file ------------------------------------------------------------------------------
def _exec_class(body_amount):
    ns = {}
    exec(textwrap.dedent(f"""
        class Amount:
            def amount(self):
                return {body_amount}
    """), ns)
    return ns["Amount"]


def test_30_classes_made_by_exec(env, store):
    assert_changed(lambda: shift_pipeline(_exec_class(1.0)), lambda: shift_pipeline(_exec_class(2.0)), env, store, 1)


def test_31_exec_function_calling_sin_or_cos(env, store):
    def fn(name):
        ns = {}
        exec(f"import numpy as np\ndef f(r):\n    return np.{name}(r)\n", ns)
        return ns["f"]

    assert_changed(lambda: shift_pipeline(fn("sin")), lambda: shift_pipeline(fn("cos")), env, store, 1)


def test_32_two_classes_with_one_name_in_one_file(env, store):
    class Amount:
        def amount(self):
            return 1.0

    first = Amount

    class Amount:  # noqa: F811 - the point of the test
        def amount(self):
            return 2.0

    assert first.__qualname__ == Amount.__qualname__
    assert_changed(lambda: shift_pipeline(first), lambda: shift_pipeline(Amount), env, store, 1)


@pytest.mark.slow
def test_33_class_in_main_hashes_by_its_code(tmp_path):
    import subprocess

    def key_of(body):
        script = tmp_path / "main_script.py"
        script.write_text(
            "from arlo_dag import code_fingerprint\n"
            "if __name__ == '__main__':\n"
            "    class Net:\n"
            f"        def forward(self, x):\n            return x * {body}\n"
            "    print(code_fingerprint(Net))\n")
        return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True).stdout

    assert key_of(2) == key_of(2)
    assert key_of(2) != key_of(3)

    def key_of_c(body):  # python -c: no file at all
        code = ("from arlo_dag import code_fingerprint\n"
                f"class Net:\n    def forward(self, x):\n        return x * {body}\n"
                "print(code_fingerprint(Net))\n")
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout

    assert key_of_c(2) != key_of_c(3)


def test_43_pandas_values(env, store):
    import pandas as pd

    from arlo_dag.identity import hash_value

    a = pd.DataFrame({"x": [1.0, 2.0]})
    b = pd.DataFrame({"x": [1.0, 3.0]})
    assert hash_value(a) == hash_value(a.copy()) != hash_value(b)
    assert hash_value(pd.Series([1, 2], name="s")) != hash_value(pd.Series([1, 2], name="t"))


# -- environment, libraries, interpreter --------------------------------------------------------------------
@pytest.mark.slow
def test_34_library_version_change(env, store, monkeypatch):
    import arlo_dag.identity.code_identity as ci

    _, before = run(fqi_pipeline(), env, store)
    sklearn_lib = ci.library_of("sklearn.ensemble._forest")
    assert sklearn_lib and "scikit-learn==" in sklearn_lib
    for mod in [m for m in list(ci._KIND) if m == "sklearn" or m.startswith("sklearn.")]:
        monkeypatch.setitem(ci._KIND, mod, "scikit-learn==999.0")
    out, after = run(fqi_pipeline(), env, store)
    assert after == ["hit", "miss", "miss"], after


def test_35_python_version_change(env, store, monkeypatch):
    import arlo_dag.identity.hashing as hashing

    _, before = run(shift_pipeline(1.0), env, store)
    monkeypatch.setattr(hashing, "runtime_identity", lambda: "cpython-9.9.9")
    _, after = run(shift_pipeline(1.0), env, store)
    assert after == ["miss", "miss"]


def test_36_environment_changed_in_place(store):
    from stages import BaseCarOnHill

    env = BaseCarOnHill(obj_name="car", verbosity=0)
    _, before = run(shift_pipeline(1.0), env, store)
    env.gamma = 0.5
    out, after = run(shift_pipeline(1.0), env, store)
    assert after == ["miss", "miss"], after
    assert out.train_data.gamma == 0.5


# -- what cannot be hashed ----------------------------------------------------------------------------------
def test_37_unhashable_value_runs_uncached_and_says_why(env, store):
    class WithBuffer:  # copyable, picklable, but its state lives in C
        def __init__(self):
            self.buffer = io.BytesIO(b"state")

        def __call__(self, r):
            return r

    p = shift_pipeline(WithBuffer())
    out, statuses = run(p, env, store)
    assert statuses == ["miss", "uncached"]
    reason = p.last_run.records[1].reason
    assert "BytesIO" in reason and "extra" in reason


@pytest.mark.slow
def test_38_keys_equal_across_processes_and_hash_seeds(tmp_path):
    import subprocess

    script = tmp_path / "keys.py"
    script.write_text(textwrap.dedent("""
        import sys
        sys.path.insert(0, sys.argv[1])
        from test_mutation_catalogue import fqi_pipeline, shift_pipeline
        from stages import BaseCarOnHill
        env = BaseCarOnHill(obj_name="car", verbosity=0)
        for p in (fqi_pipeline(), shift_pipeline({1.0, 2.0, 3.0})):
            print([n.key for n in p.plan(env=env).nodes])
    """))
    tests_dir = str(__import__("pathlib").Path(__file__).parent)
    outs = set()
    for seed in ("0", "12345"):
        res = subprocess.run([sys.executable, str(script), tests_dir], capture_output=True, text=True,
                             env={**__import__("os").environ, "PYTHONHASHSEED": seed})
        assert res.returncode == 0, res.stderr[-2000:]
        outs.add(res.stdout)
    assert len(outs) == 1 and "None" not in next(iter(outs))


def test_39_real_hyperparameter_value(env, store):
    class RealShift(Shift):
        def default_algo_params(self):
            return {"extra": Real(hp_name="extra", current_actual_value=0.0, obj_name="x")}

    def make(v):
        shift = RealShift(eval_metric=_metric(), obj_name="shift", verbosity=0,
                          algo_params={"extra": Real(hp_name="extra", current_actual_value=v, obj_name="x")})
        return OfflineRLPipeline(list_of_block_objects=[_gen(), shift], eval_metric=_metric(), obj_name="c",
                                 verbosity=0)

    assert_changed(lambda: make(0.25), lambda: make(0.5), env, store, 1)


# -- environments built from factories, categorical values ----------------------------------------------
def _car_factory(gamma):
    from stages import BaseCarOnHill

    def make(**kwargs):
        env = BaseCarOnHill(obj_name="car", verbosity=0)
        env.gamma = gamma
        return env

    return make


def test_40_envspec_from_a_partial_or_closure_factory(store):
    from arlo_dag import EnvSpec
    from stages import BaseCarOnHill

    def car(gamma, obj_name="car"):
        env = BaseCarOnHill(obj_name=obj_name, verbosity=0)
        env.gamma = gamma
        return env

    by_partial = [EnvSpec(functools.partial(car, g)) for g in (0.5, 0.99)]
    by_closure = [EnvSpec(_car_factory(g)) for g in (0.5, 0.99)]
    for a, b in (by_partial, by_closure):
        assert a.fingerprint() != b.fingerprint()
        _, before = run(shift_pipeline(1.0), a, store)
        out, after = run(shift_pipeline(1.0), b, store)
        assert after == ["miss", "miss"], after
        assert out.train_data.gamma == 0.99


@pytest.mark.slow
def test_41_list_valued_categorical(env, store):
    assert_changed(lambda: shift_pipeline([64.0, 64.0]), lambda: shift_pipeline([300.0, 300.0]), env, store, 1)


def test_42_object_valued_categorical(env, store):
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter

    def policy_scalar_pipeline(eps):
        class EpsShift(Shift):
            stage_function = staticmethod(stage("1")(
                lambda p, d, e, s: shift_stage({**p, "extra": p["extra"]._epsilon.get_value()}, d, e, s)))

        EpsShift.__qualname__ = "EpsShift"
        return shift_pipeline(EpsGreedy(epsilon=Parameter(value=eps)), block_cls=EpsShift)

    assert_changed(lambda: policy_scalar_pipeline(0.1), lambda: policy_scalar_pipeline(0.3), env, store, 1)


TRANSFORMS = [lambda r: r]  # a module-level list of functions, changed in place by test 44


@stage(version="1")
def transforms_stage(params, data, env, seed):
    rewards = data.get_rewards()
    for fn in TRANSFORMS:
        rewards = fn(rewards)
    return BlockOutput(obj_name=params["block_obj_name"], env=env, train_data=data.copy_with(rewards=rewards))


class Transforms(Shift):
    stage_function = staticmethod(transforms_stage)


@pytest.mark.slow
def test_44_function_replaced_inside_a_module_level_list(env, store):
    original = TRANSFORMS[0]
    try:
        _, before = run(shift_pipeline(0.0, block_cls=Transforms), env, store)
        TRANSFORMS[0] = lambda r: r + 1.0  # same list object, another function in it
        out, after = run(shift_pipeline(0.0, block_cls=Transforms), env, store)
        assert after == ["hit", "miss"], after
        uncached, _ = run(shift_pipeline(0.0, block_cls=Transforms), env, False)
        assert result_of(out) == result_of(uncached)
    finally:
        TRANSFORMS[0] = original



class _Point(collections.namedtuple("_Point", "x y")):
    pass


class _WithProperty:
    def __init__(self):
        self.base = 1.0

    @property
    def offset(self):
        return 2.0

    def amount(self):
        return self.base + self.offset


class _WithOtherProperty(_WithProperty):
    @property
    def offset(self):
        return 5.0


@functools.lru_cache(maxsize=None)
def _cached_one(n):
    return 1.0


@functools.lru_cache(maxsize=None)
def _cached_two(n):
    return 2.0


def _value_pairs():
    import pandas as pd

    return {
        "pandas_dataframe": (lambda: pd.DataFrame({"x": [1.0, 2.0]}), lambda: pd.DataFrame({"x": [1.0, 3.0]})),
        "pandas_series": (lambda: pd.Series([1.0, 2.0]), lambda: pd.Series([1.0, 4.0])),
        "random_state": (lambda: np.random.RandomState(1), lambda: np.random.RandomState(2)),
        "regex": (lambda: re.compile("ab"), lambda: re.compile("abc")),
        "bytes": (lambda: b"\x01", lambda: b"\x02"),
        "complex": (lambda: 1 + 1j, lambda: 1 + 2j),
        "ordered_dict": (lambda: collections.OrderedDict(a=1.0), lambda: collections.OrderedDict(a=2.0)),
        "defaultdict": (lambda: collections.defaultdict(float, a=1.0), lambda: collections.defaultdict(float, a=3.0)),
        "namedtuple": (lambda: _Point(1.0, 2.0), lambda: _Point(1.0, 3.0)),
        "ufunc": (lambda: np.sin, lambda: np.cos),
        "lru_cache_function": (lambda: lambda r: r * _cached_one(0), lambda: lambda r: r * _cached_two(0)),
        "class_with_a_property": (lambda: _WithProperty, lambda: _WithOtherProperty),
    }


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(_value_pairs()))
def test_45_more_value_kinds(kind, env, store):
    before, after = _value_pairs()[kind]
    assert_changed(lambda: shift_pipeline(before()), lambda: shift_pipeline(after()), env, store, 1)


# -- a caller's remembered digest after its callee was digested again by another walk ------------------------
CALLEE_FACTOR = 1.0


def _callee(r):
    return r * CALLEE_FACTOR


def _caller(r):
    return _callee(r) + 0.0


@pytest.mark.slow
def test_46_callers_memo_is_not_reused_after_its_callee_was_digested_again(env, store):
    """The constant ``_callee`` reads changes, and a walk that reaches ``_callee`` first (here: keying
    ``_callee`` itself) digests it again before the pipeline's walk reaches ``_caller``: the caller's
    remembered digest embeds the callee's old one and must not be reused (it was, in a long-lived
    process: a wrong hit for a changed helper, or a miss after it changed back)."""
    global CALLEE_FACTOR
    from arlo_dag.identity import hash_value

    try:
        _, before = run(shift_pipeline(_caller), env, store)
        assert before == ["miss", "miss"]
        CALLEE_FACTOR = 3.0
        hash_value(_callee)  # another stage, or another plan, that reaches the callee directly
        out, after = run(shift_pipeline(_caller), env, store)
        assert after == ["hit", "miss"], after
        uncached, _ = run(shift_pipeline(_caller), env, False)
        assert result_of(out) == result_of(uncached)
        CALLEE_FACTOR = 1.0
        hash_value(_callee)
        _, back = run(shift_pipeline(_caller), env, store)
        assert back == ["hit", "hit"], back  # changed back: the first run's entry again, not a miss
    finally:
        CALLEE_FACTOR = 1.0
