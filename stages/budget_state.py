"""What the budget-declaring stages (issue 14) keep at each point besides their model: the global
random generators' states, and FQI's iteration-by-iteration fit.

A continued run must give the result of a run from scratch (see :mod:`arlo_dag.engine.continuation`).
MushroomRL and scikit-learn draw from numpy's global generator (a regressor with ``random_state=None``,
an ``EpsGreedy`` policy), torch from its own and a few libraries from Python's ``random``: a point
holds all three (:func:`global_rng_states`), and a resumed run sets them back
(:func:`set_global_rng_states`) before its first step.
"""

import contextlib
import random

import numpy as np

from arlo_dag import MemoDict
from arlo_dag.engine.continuation import offer_point, resume_point

__all__ = ["global_rng_states", "set_global_rng_states", "fit_fitted_q_iterations", "parsed_once"]

_PARSED = MemoDict()  # id(dataset) -> (dataset, its parse): only while a fit of it runs (see parsed_once)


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


def fit_fitted_q_iterations(agent, dataset, n_iterations, params):
    """Fit a MushroomRL ``FQI`` / ``DoubleFQI`` agent for ``n_iterations``, one iteration per call of
    its ``fit`` (the same loop body as one call with all the iterations), offering the state after
    each iteration as a budget point and resuming from the point the engine gives.

    The state at iteration ``k`` is the agent (its regressors and its last targets: everything the
    next iteration reads) and the global generators: so a run continued from ``k`` refits exactly
    what a run from scratch would (bitwise), whatever the regressor's ``random_state``.

    Args:
        agent: a fresh MushroomRL FQI or DoubleFQI agent (built after seeding, as from scratch).
        dataset (list): MushroomRL's dataset.
        n_iterations (int): the budget.
        params (dict): the stage's params (``block_resume_from`` / ``block_checkpoint`` read here).

    Returns:
        the fitted agent (the given one, or the resumed one when the run continued).
    """
    from mushroom_rl.utils.parameters import to_parameter

    start = 0
    point = resume_point(params)
    if point is not None and point.value <= n_iterations:
        agent, start = point.state["agent"], point.value
        set_global_rng_states(point.state["rng"])
    agent._n_iterations = to_parameter(1)
    with parsed_once(agent, dataset):
        for done in range(start + 1, n_iterations + 1):
            agent.fit(dataset)
            offer_point(params, done, {"agent": agent, "rng": global_rng_states()})
    agent._n_iterations = to_parameter(n_iterations)
    return agent


def _parse_dataset_once(dataset, features=None):
    """MushroomRL's ``parse_dataset``, answered from :data:`_PARSED` for a dataset registered there."""
    from mushroom_rl.utils.dataset import parse_dataset

    known = _PARSED.get(id(dataset)) if features is None else None
    if known is not None and known[0] is dataset:
        return known[1]
    return parse_dataset(dataset, features)


@contextlib.contextmanager
def parsed_once(agent, dataset):
    """While the block runs, MushroomRL's ``FQI.fit`` gets ``dataset`` parsed once instead of at each call
    (for an ``agent`` whose ``fit`` is FQI's own; any other, DoubleFQI included, is left as it is).

    ``FQI.fit`` parses its whole dataset into arrays at every call (13 ms for 5,000 samples here, 15 % of
    an iteration), and :func:`fit_fitted_q_iterations` calls it once per iteration.  The arrays are the same
    each time and FQI never changes them in place (it builds each target anew), so the parse is made once
    and handed back for this very list (by identity) until the block ends; any other dataset (DoubleFQI's
    halves, another thread's FQI) is parsed as before.  The name is replaced once in MushroomRL's ``fqi``
    module by :func:`_parse_dataset_once`, which falls through to the original.
    """
    from mushroom_rl.algorithms.value.batch_td import fqi
    from mushroom_rl.utils.dataset import parse_dataset

    if type(agent).fit is not fqi.FQI.fit:
        yield
        return
    fqi.parse_dataset = _parse_dataset_once
    key = id(dataset)
    _PARSED[key] = (dataset, parse_dataset(dataset))
    try:
        yield
    finally:
        _PARSED.pop(key, None)
