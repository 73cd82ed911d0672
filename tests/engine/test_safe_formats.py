"""The formats of an entry's files: what runs no code when read, and what comes back."""

import io
import random
import zipfile

import numpy as np
import pytest

from arlo_dag.engine import safe_formats
from arlo_dag.engine.point_index import ItemRefs, Onward
from arlo_dag.engine.store_files import format_of

X = np.random.default_rng(0).random((60, 3))
Y = X @ np.array([1.0, -2.0, 0.5])


class _Holder:
    """A user's object with no safe form: it stays in the pickle skeleton, its leaves do not."""


def test_a_budget_point_is_json_and_arrays():
    import torch

    state = Onward({"targets": [Y], "rng": {"numpy": np.random.get_state(), "python": random.getstate(),
                                            "torch": torch.get_rng_state()},
                    "n": np.int64(3), "items": ItemRefs(name="points", n=2), (1, "a"): None, "__t__": [1.5]})
    files = safe_formats.encode(state, "state", classes=(Onward, ItemRefs))
    assert sorted(files) == ["state.json", "state.npz", "state.safetensors"]
    assert not safe_formats.holds_pickle(files, "state")
    back = safe_formats.decode(files, "state", classes=(Onward, ItemRefs))
    assert isinstance(back, Onward) and np.array_equal(back.state["targets"][0], Y)
    assert back.state["rng"]["python"] == random.getstate() and type(back.state["n"]) is np.int64
    assert back.state["items"] == ItemRefs(name="points", n=2) and back.state[(1, "a")] is None
    assert back.state["__t__"] == [1.5]
    assert torch.equal(back.state["rng"]["torch"], torch.get_rng_state())
    with pytest.raises(safe_formats.UnsafeContentError, match="Onward"):  # a class the reader was not given
        safe_formats.decode(files, "state")


def test_models_and_arrays_leave_the_skeleton_and_come_back_equal():
    import catboost
    import torch
    import xgboost
    from sklearn.ensemble import ExtraTreesRegressor

    holder = _Holder()
    holder.forest = ExtraTreesRegressor(n_estimators=3, random_state=0).fit(X, Y)
    holder.same_forest = holder.forest
    holder.xgb = xgboost.XGBRegressor(n_estimators=3, max_depth=2).fit(X, Y)
    holder.cat = catboost.CatBoostRegressor(iterations=3, verbose=False, allow_writing_files=False).fit(X, Y)
    holder.net = torch.nn.Linear(3, 2)
    holder.alias = holder.net.weight.detach()  # the same memory: safetensors would refuse both
    holder.array, holder.objects = np.arange(4), np.array([1, "a"], dtype=object)
    holder.fortran = np.asfortranarray(np.arange(12.0).reshape(3, 4))
    holder.records = np.array([(1, 2.5)], dtype=[("i", "<i2"), ("x", "<f8")])
    files = safe_formats.encode(holder, "artefacts")
    assert {format_of(n) for n in files} == {"cloudpickle", "xgboost-ubj", "catboost-cbm", "json", "npz",
                                            "safetensors"}
    assert any(n.endswith(".sklearn.json") for n in files)  # the forest's state: JSON and arrays, no skops
    assert len(files["artefacts.pkl"]) < 20_000  # only the skeleton: the forest is in its .sklearn.json file
    back = safe_formats.decode(files, "artefacts")
    assert back.forest is back.same_forest and np.array_equal(back.forest.predict(X), holder.forest.predict(X))
    assert np.array_equal(back.xgb.predict(X), holder.xgb.predict(X))
    assert back.xgb.get_params()["max_depth"] == 2
    assert np.array_equal(back.cat.predict(X), holder.cat.predict(X))
    assert isinstance(back.net.weight, torch.nn.Parameter) and back.net.weight.requires_grad
    assert torch.equal(back.net.weight, holder.net.weight) and back.objects.tolist() == [1, "a"]
    for name in ("array", "fortran", "records"):
        got = getattr(back, name)
        assert np.array_equal(got, getattr(holder, name)) and got.flags.writeable and got.flags.aligned
    assert back.fortran.flags.f_contiguous and back.records.dtype == holder.records.dtype


def test_an_array_that_would_unpickle_is_refused():
    buf = io.BytesIO()
    np.savez(buf, a0=np.array([1, "a"], dtype=object))  # np.savez pickles an object array
    planted = {"artefacts.json": b'{"__t__": "ref", "v": ["npy", "a0"]}', "artefacts.npz": buf.getvalue()}
    with pytest.raises(safe_formats.UnsafeContentError, match="objects"):
        safe_formats.decode(planted, "artefacts")


@pytest.mark.slow
def test_an_estimator_holding_untrusted_types_stays_in_the_skeleton_and_a_planted_one_is_refused():
    from sklearn.preprocessing import FunctionTransformer

    odd = FunctionTransformer(func=_Holder)  # a user's class inside: skops would need to trust it
    files = safe_formats.encode({"t": odd}, "artefacts")
    assert not any(n.endswith(".skops") for n in files)
    # a .skops file naming a type outside the trusted list is refused before skops builds anything
    import skops.io

    blob = skops.io.dumps(odd)
    planted = {"artefacts.json": b'{"t": {"__t__": "ref", "v": ["skops", "artefacts.0.skops"]}}',
               "artefacts.0.skops": blob}
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        assert b"_Holder" in zf.read("schema.json")
    with pytest.raises(safe_formats.UnsafeContentError, match="trusted list"):
        safe_formats.decode(planted, "artefacts")
    with pytest.raises(safe_formats.UnsafeContentError, match="does not hold"):
        safe_formats.decode({"artefacts.json": b'{"__t__": "ref", "v": ["npy", "a0"]}'}, "artefacts")


def test_an_estimators_json_state_names_only_scikit_learn_estimators():
    import json

    from sklearn.linear_model import LinearRegression
    from sklearn.tree import DecisionTreeRegressor

    for est in (LinearRegression().fit(X, Y), DecisionTreeRegressor(max_depth=3, random_state=0).fit(X, Y)):
        files = safe_formats.encode({"m": est}, "artefacts")
        [name] = [n for n in files if n.endswith(".sklearn.json")]
        back = safe_formats.decode(files, "artefacts")["m"]
        assert type(back) is type(est) and np.array_equal(back.predict(X), est.predict(X))
    state = json.loads(files[name])
    for planted in ("os:system", "subprocess:Popen", "sklearn.utils:Bunch", "sklearn.base:clone"):
        bad = dict(files, **{name: json.dumps({**state, "sk": planted}).encode()})
        with pytest.raises(safe_formats.UnsafeContentError, match="scikit-learn estimator"):
            safe_formats.decode(bad, "artefacts")
