"""What the budget-declaring stages keep at each budget point besides their own state: the global random
generators' states, and FQI's iteration-by-iteration fit with its lean points.

A continued run must give the result of a run from scratch (see :mod:`arlo_dag.engine.continuation`).
MushroomRL and scikit-learn draw from numpy's global generator (a regressor with ``random_state=None``,
an ``EpsGreedy`` policy), torch from its own and a few libraries from Python's ``random``: a point
holds all three (:func:`global_rng_states`), and a resumed run sets them back
(:func:`set_global_rng_states`) before its first step.

MushroomRL's ``ReplayMemory`` is written in points without its empty slots and with its entries stacked
into arrays (:func:`compact_replay_memory`, registered with
:func:`arlo_dag.engine.continuation.register_point_reducer`): a memory of ``max_replay_size`` 10^6
otherwise pickles a million ``None`` per field, and each transition's arrays one by one.
"""

import random

import numpy as np

from arlo_dag.engine.continuation import offer_point, onward, point_wanted, register_point_reducer, resume_point

__all__ = ["global_rng_states", "set_global_rng_states", "fit_fitted_q_iterations", "fits_afresh",
           "compact_replay_memory", "register_replay_memory_reducer"]

_MEMORY_FIELDS = ("_states", "_actions", "_rewards", "_next_states", "_absorbing", "_last")


def global_rng_states():
    """The states of numpy's, Python's and (when imported) torch's global generators."""
    import sys

    torch = sys.modules.get("torch")
    return {"numpy": np.random.get_state(), "python": random.getstate(),
            "torch": None if torch is None else torch.get_rng_state()}


def set_global_rng_states(states):
    """Set the global generators back to ``states`` (from :func:`global_rng_states`)."""
    np.random.set_state(states["numpy"])
    random.setstate(states["python"])
    if states.get("torch") is not None:
        import torch

        torch.set_rng_state(states["torch"])


def _models(approximator):
    """The regressors inside a MushroomRL ``Regressor`` (through its action regressor, Q-regressor and
    ensembles)."""
    from mushroom_rl.approximators import Regressor
    from mushroom_rl.approximators._implementations.action_regressor import ActionRegressor
    from mushroom_rl.approximators._implementations.ensemble import Ensemble
    from mushroom_rl.approximators._implementations.q_regressor import QRegressor

    if isinstance(approximator, Regressor):
        yield from _models(approximator._impl)
    elif isinstance(approximator, ActionRegressor):
        for model in approximator.model:
            yield from _models(model)
    elif isinstance(approximator, Ensemble):
        for model in approximator._model:
            yield from _models(model)
    elif isinstance(approximator, QRegressor):
        yield from _models(approximator.model)
    else:
        yield approximator


def _fits_afresh(model):
    from .approximators import MultiOutputQRegressor, ShapeFreeRegressor

    if isinstance(model, ShapeFreeRegressor):
        model = model.model
    if isinstance(model, MultiOutputQRegressor) or type(model).__module__.startswith("torch"):
        return False  # fitted on its own previous predictions / trained on from its weights
    get_params = getattr(model, "get_params", None)
    if get_params is None:
        return False
    try:
        settings = get_params()
    except Exception:  # noqa: BLE001 - an estimator that cannot say: treat its fit as stateful
        return False
    return not settings.get("warm_start", False)


def fits_afresh(approximator):
    """Whether every regressor in a MushroomRL ``approximator`` learns each ``fit`` from that call's data
    alone (and the global generators): scikit-learn-style estimators (``get_params``, scikit-learn's
    contract that ``fit`` starts over) without ``warm_start`` (XGBoost, CatBoost and the like included).
    Not torch models (trained on from their weights) nor :class:`~stages.common.approximators.MultiOutputQRegressor`
    (its targets are its own previous predictions)."""
    return all(_fits_afresh(m) for m in _models(approximator))


def _parsed(dataset, double):
    """``[(state, action, reward, next_state, absorbing)]``: the whole dataset (FQI) or its two halves in
    order (DoubleFQI), parsed once for every iteration as MushroomRL parses them at each."""
    from mushroom_rl.utils import dataset as mushroom_dataset

    if not double:
        return [mushroom_dataset.parse_dataset(dataset)[:5]]
    half = len(dataset) // 2
    return [mushroom_dataset.parse_dataset(dataset[i * half:(i + 1) * half])[:5] for i in range(2)]


def _next_targets(agent, parts, double):
    """The regression targets of the next iteration from the current Q-function (MushroomRL's ``FQI.fit``
    / ``DoubleFQI.fit`` loop body, operation for operation)."""
    gamma = agent.mdp_info.gamma
    if not double:
        _state, _action, reward, next_state, absorbing = parts[0]
        q = agent.approximator.predict(next_state)
        if np.any(absorbing):
            q *= 1 - absorbing.reshape(-1, 1)
        max_q = np.max(q, axis=1)
        return [reward + gamma * max_q]
    targets = []
    for i in range(2):
        _state, _action, reward, next_state, absorbing = parts[i]
        q_i = agent.approximator.predict(next_state, idx=i)
        amax_q = np.expand_dims(np.argmax(q_i, axis=1), axis=1)
        max_q = agent.approximator.predict(next_state, amax_q, idx=1 - i)
        if np.any(absorbing):
            max_q *= 1 - absorbing
        targets.append(reward + gamma * max_q)
    return targets


def _fit(agent, parts, targets, double):
    for i, (state, action, _reward, _next_state, _absorbing) in enumerate(parts):
        if double:
            agent.approximator.fit(state, action, targets[i], idx=i, **agent._fit_params)
        else:
            agent.approximator.fit(state, action, targets[i], **agent._fit_params)
    agent._target = list(targets) if double else targets[0]


def fit_fitted_q_iterations(agent, dataset, n_iterations, context, on_iteration=None):
    """Fit a MushroomRL ``FQI`` / ``DoubleFQI`` agent for ``n_iterations`` (MushroomRL's loop body, one
    iteration at a time on a dataset parsed once), offering the state after each iteration as a budget
    point and resuming from the point the engine gives.

    Iteration ``k + 1`` reads only its regression targets (computed from the Q-function of iteration
    ``k``: one float per sample) and the global generators, when every regressor learns each fit afresh
    (:func:`fits_afresh`: scikit-learn's regressors, XGBoost...).  Then the point at ``k`` holds just
    those: ``onward({'targets': [array per dataset part], 'rng': ...})`` (an onward point: it continues a
    run with a larger budget, and the fitted Q-function at ``k`` is the output of the node whose budget
    is ``k``).  A resumed run builds its agent fresh, as from scratch, and fits iteration ``k + 1`` on the
    stored targets.  Otherwise (a torch regressor trained on from its weights, a q_regressor fitted on its
    own predictions, a ``warm_start`` estimator) the point holds the whole agent and the generators.
    Either way a continued run refits exactly what a run from scratch would (bitwise), whatever the
    regressor's ``random_state``.

    Args:
        agent: a fresh MushroomRL FQI or DoubleFQI agent (built after seeding, as from scratch).
        dataset (list): MushroomRL's dataset.
        n_iterations (int): the budget.
        context (StageContext, None): the stage's context (the point it resumes from, where its points go;
            None: no continuation).
        on_iteration (callable, None): ``on_iteration(done, agent)`` after each iteration (and its point):
            the FQI stage reports the iteration's policy to the trial's pruner there.

    Returns:
        the fitted agent (the given one, or the resumed one when the run continued from a whole agent).
    """
    from mushroom_rl.algorithms.value import DoubleFQI

    double = isinstance(agent, DoubleFQI)
    parts = _parsed(dataset, double)
    lean = fits_afresh(agent.approximator)
    start, targets = 0, None
    point = resume_point(context)
    if point is not None and point.value <= n_iterations:
        if lean and point.onward and point.value < n_iterations and "targets" in point.state:
            start, targets = point.value, list(point.state["targets"])
            set_global_rng_states(point.state["rng"])
        elif not lean and not point.onward and "agent" in point.state:
            from mushroom_rl.utils.parameters import to_parameter

            agent, start = point.state["agent"], point.value
            agent._n_iterations = to_parameter(n_iterations)  # the storing run's budget otherwise
            set_global_rng_states(point.state["rng"])
    for done in range(start + 1, n_iterations + 1):
        if targets is None:  # the first iteration fits the rewards; a resumed whole agent its own next targets
            targets = [part[2] for part in parts] if done == 1 else _next_targets(agent, parts, double)
        _fit(agent, parts, targets, double)
        if lean and done == n_iterations and not point_wanted(context, done):
            offer_point(context, done, None)  # the targets after the last iteration serve only a point
        elif lean:
            targets = _next_targets(agent, parts, double)
            offer_point(context, done, onward({"targets": targets, "rng": global_rng_states()}))
        else:
            targets = None
            offer_point(context, done, {"agent": agent, "rng": global_rng_states()})
        if on_iteration is not None:  # after the point: a trial stopped here keeps the iterations it fitted
            on_iteration(done, agent)
    return agent


def _pack(entries):
    """``entries`` (a list) as compactly as they come back exactly: arrays of one dtype and shape stacked,
    scalars of one type (Python's or numpy's) in one array, anything else as the list itself."""
    if entries and all(type(e) is np.ndarray for e in entries):
        first = entries[0]
        if all(e.dtype == first.dtype and e.shape == first.shape for e in entries):
            return ("rows", np.stack(entries))
    if entries:
        kind = type(entries[0])
        if (kind in (float, bool, int) or issubclass(kind, np.generic)) and all(type(e) is kind for e in entries):
            packed = np.array(entries)
            if packed.dtype != object and (kind is not int or packed.dtype.kind == "i"):
                return ("python" if kind in (float, bool, int) else "numpy", packed)
    return ("list", list(entries))


def _unpack(packed):
    kind, data = packed
    if kind == "rows":
        return list(data)  # views of the stacked rows: the same dtype, shape and values
    if kind == "python":
        return data.tolist()  # Python floats, bools or ints again
    if kind == "numpy":
        return list(data)  # numpy scalars of the same type
    return data


def _rebuild_replay_memory(cls, state, packed, n_filled):
    memory = cls.__new__(cls)
    memory.__dict__.update(state)
    for name, fields in packed.items():
        setattr(memory, name, _unpack(fields) + [None] * (memory._max_size - n_filled))
    return memory


def compact_replay_memory(memory):
    """How a MushroomRL ``ReplayMemory`` is written in a budget point (a ``__reduce__`` tuple): only its
    filled slots (``[0, idx)``, or all of them once it is full), each field's transitions stacked when
    they are arrays of one dtype and shape (or scalars of one type); the empty slots are put back as
    ``None`` when it is read.  The rebuilt memory holds equal values of the same types in the same slots,
    so it samples and returns exactly what the original would."""
    n_filled = memory._max_size if memory._full else memory._idx
    state = dict(vars(memory))
    packed = {name: _pack(state.pop(name)[:n_filled]) for name in _MEMORY_FIELDS}
    return _rebuild_replay_memory, (type(memory), state, packed, n_filled)


def register_replay_memory_reducer():
    """Register :func:`compact_replay_memory` for MushroomRL's ``ReplayMemory`` (imports MushroomRL: the online
    blocks' modules call it when imported, so that the offline blocks load no MushroomRL with this module)."""
    from mushroom_rl.utils.replay_memory import ReplayMemory

    register_point_reducer(ReplayMemory, compact_replay_memory)
