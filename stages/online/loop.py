"""The training half of an online block: MushroomRL's ``Core`` loop, with the policy stored
at every evaluation point and no metric anywhere.

The stage of every online block is ``run_online_training(params, env, seed, builder)`` where
``builder(params, mdp_info, name)`` returns an :class:`AgentBundle` (the MushroomRL agent and how to
read its current policy).  The loop:

1. builds a fresh, seeded environment from the ``EnvSpec`` (its ``info`` is the MDP information),
   seeds numpy/torch, runs with one torch thread (:func:`arlo_dag.core.threads.one_torch_thread`);
2. stores the untrained policy (the first evaluation point, at 0 steps);
3. for agents with a replay buffer, fills it with ``initial_replay_size`` steps (counted in the
   steps) and stores the policy again;
4. runs ``n_epochs`` of ``core.learn(n_steps | n_episodes, n_steps_per_fit | n_episodes_per_fit)``,
   storing the policy after each.

These are the points where ARLO evaluates; the evaluation node
(:func:`stages.online.base.online_evaluation_stage`) turns them into ``dict_of_evals`` with the
block's metric, so a new metric re-runs only that node.  Training never sees the metric: ARLO's
interleaved evaluation could change what is learnt (a non-batch ``DiscountedReward`` reseeds numpy's
global generator, which MushroomRL explores with); here it cannot.

Each point is an :class:`EvaluationPoint`: the environment steps so far, the epochs completed and
the policy as the block outputs it (made deterministic when the block says so): a copy, small
(networks are pickled as state dicts, see :class:`stages.common.networks.TorchPredictor`) and exact.

The loop is a sequence of epochs over one :class:`_Training` state.  Every ``Core.learn`` call
starts a new episode, so the state at an epoch's end is the agent (networks, optimisers, replay
memory, parameter schedules), the environment's generator, numpy's, torch's and Python's global
generators and the step counter: what a budget point holds to resume ``epoch()`` from it with the same
result as an uninterrupted run.  Nothing less continues bitwise: the next epoch samples the replay
memory, steps the optimisers from their moments, explores with the schedules and the generators.  It is
written compactly: a replay memory without its empty slots and with its transitions stacked
(:func:`stages.common.budget_state.compact_replay_memory`), and the evaluation points so far, which the output
needs but training does not, each once as its own entry (:func:`arlo_dag.engine.continuation.itemised`),
not again in every later point (which would grow as the square of the epochs).

A non-finite transition (reward or state), non-finite weights after a fit, or a numerical failure
(``ValueError``, ``RuntimeError``, ``FloatingPointError``, ``AssertionError``) that leaves non-finite
weights raises :class:`arlo_dag.StageError`.
"""

import copy
from dataclasses import dataclass, field

import numpy as np
from mushroom_rl.core import Core

from arlo_dag import BasePolicy, BlockOutput
from arlo_dag.core.errors import ArloValueError, StageError
from arlo_dag.core.threads import one_torch_thread
from arlo_dag.engine.continuation import itemised, offer_point, resume_point
from arlo_dag.tuners.pruning import report_epoch
from arlo_dag.units import build_env

from ..common.budget_state import global_rng_states, register_replay_memory_reducer, set_global_rng_states
from ..offline.base import seed_global_generators

register_replay_memory_reducer()  # budget points hold a ReplayMemory's filled slots only

__all__ = ["AgentBundle", "EvaluationPoint", "run_online_training", "loop_params", "check_loop_params", "output_policy",
           "NonFiniteTransition"]

LOOP_KEYS = ("n_epochs", "n_steps", "n_steps_per_fit", "n_episodes", "n_episodes_per_fit")

# What a numerical failure inside MushroomRL or torch raises (torch's distributions: ValueError on a
# NaN parameter; numpy's choice: ValueError on NaN probabilities; LAPACK: LinAlgError, a ValueError).
_NUMERICAL_FAILURES = (ValueError, RuntimeError, FloatingPointError, AssertionError)


@dataclass
class AgentBundle:
    """What a block's builder returns.

    Attributes:
        agent: the MushroomRL agent.
        make_policy (callable): ``make_policy()`` -> (policy, approximator) of the agent's current
            state; the approximator must be a copy (a :class:`~stages.common.networks.TorchPredictor` or a
            deep-copied numpy regressor) and fit :meth:`arlo_dag.BasePolicy.greedy_actions`; the
            policy may be the live one (it is copied when it is kept).
        initial_replay_size (int): steps of the initial replay fill (0: no replay buffer).
        weights (callable, None): ``weights()`` -> list of arrays checked for NaN after each fit.
        extras (dict): anything else worth recording.
    """

    agent: object
    make_policy: object
    initial_replay_size: int = 0
    weights: object = None
    extras: dict = field(default_factory=dict)


@dataclass
class EvaluationPoint:
    """The policy at one point where ARLO evaluates an online block.

    Attributes:
        steps (int): environment steps so far (the key of ``dict_of_evals``).
        epochs (int): learning epochs completed (0 for the untrained policy and after the replay fill).
        policy (BasePolicy): the policy as the block outputs it at that point.
    """

    steps: int
    epochs: int
    policy: object


def loop_params(params):
    """The five loop settings from ``params`` (ints or None)."""
    out = {}
    for k in LOOP_KEYS:
        v = params.get(k)
        out[k] = None if v is None else int(v)
    return out


def check_loop_params(params, name):
    """Raise :class:`ArloValueError` unless the loop settings are usable by ``Core.learn``.

    Exactly one of ``n_steps`` / ``n_episodes`` and exactly one of ``n_steps_per_fit`` /
    ``n_episodes_per_fit`` must be set (>= 1); ``n_epochs`` must be >= 1.
    """
    p = loop_params(params)
    if p["n_epochs"] is None or p["n_epochs"] < 1:
        raise ArloValueError(f"Block '{name}': 'n_epochs' must be an int >= 1, got {params.get('n_epochs')!r}.")
    for a, b in (("n_steps", "n_episodes"), ("n_steps_per_fit", "n_episodes_per_fit")):
        if (p[a] is None) == (p[b] is None):
            raise ArloValueError(f"Block '{name}': exactly one of '{a}' and '{b}' must be set, got {a}={p[a]!r}, "
                                 f"{b}={p[b]!r}.")
        for k in (a, b):
            if p[k] is not None and p[k] < 1:
                raise ArloValueError(f"Block '{name}': '{k}' must be >= 1, got {p[k]!r}.")
    return p


class NonFiniteTransition(StageError):
    """The environment returned a NaN or infinite reward or state."""


class _StepCounter:
    """Core's ``callback_step``: counts environment steps and refuses non-finite transitions."""

    def __init__(self, name):
        self.name = name
        self.steps = 0

    def __call__(self, samples):
        for _state, _action, reward, next_state, *_ in samples:  # a state is the previous next_state
            if not (np.all(np.isfinite(reward)) and np.all(np.isfinite(next_state))):
                raise NonFiniteTransition(f"Block '{self.name}': the environment returned a NaN or inf reward or "
                                          f"state at step {self.steps + 1} (reward {reward!r}).")
        self.steps += len(samples)


def output_policy(policy, approx, regressor_type, name, deterministic):
    """The :class:`BasePolicy` an online block outputs from ``make_policy()``'s pair (a copy).

    A deterministic one holds only the approximator (already a copy); otherwise the MushroomRL
    policy is deep-copied, so that learning on does not change it.
    """
    if not deterministic:
        policy = copy.deepcopy(policy)
    out = BasePolicy(policy=policy, regressor_type=regressor_type, approximator=approx, obj_name=f"{name}_policy")
    return out.make_deterministic() if deterministic else out


class _Training:
    """The state of one training run: agent, core and step counter (what a continuation would keep)."""

    def __init__(self, params, env, seed, builder):
        self.name = params["block_obj_name"]
        self.loop = check_loop_params(params, self.name)
        self.regressor_type = params["block_regressor_type"]
        self.deterministic = bool(params.get("block_deterministic_output_policy", True))
        seed_global_generators(seed)
        mdp = build_env(env, seed)
        self.bundle = builder(params, mdp.info, self.name)
        self.counter = _StepCounter(self.name)
        self.core = Core(self.bundle.agent, mdp, callback_step=self.counter)
        self.epochs = 0

    def policy(self):
        return output_policy(*self.bundle.make_policy(), self.regressor_type, self.name, self.deterministic)

    def point(self):
        return EvaluationPoint(steps=self.counter.steps, epochs=self.epochs, policy=self.policy())

    def learn(self, when, **kw):
        try:
            self.core.learn(quiet=True, **kw)
        except _NUMERICAL_FAILURES as exc:
            if self._weights_finite():
                raise
            raise StageError(f"Block '{self.name}': learning produced NaN or inf weights ({when}): "
                             f"{type(exc).__name__}: {str(exc)[:200]}") from exc
        if not self._weights_finite():
            raise StageError(f"Block '{self.name}': learning produced NaN or inf weights ({when}).")

    def _weights_finite(self):
        weights = self.bundle.weights() if self.bundle.weights is not None else []
        return all(np.all(np.isfinite(np.asarray(w, dtype=float))) for w in weights)

    def fill_replay(self):
        size = self.bundle.initial_replay_size
        self.learn("the initial replay fill", n_steps=size, n_steps_per_fit=size)

    def epoch(self):
        run = {k: v for k, v in self.loop.items() if k != "n_epochs" and v is not None}
        self.learn(f"epoch {self.epochs}", **run)
        self.epochs += 1


def run_online_training(params, env, seed, builder, context=None):
    """The shared online training stage (see the module docstring).

    Args:
        params (dict): hyper-parameter values and block settings (``block_obj_name``,
            ``block_regressor_type``, ``block_deterministic_output_policy``, default True).
        env (EnvSpec): the environment.
        seed (int): the stage's seed.
        builder (callable): ``builder(params, mdp_info, name) -> AgentBundle``.
        context (StageContext, None): the stage's context (its budget continuation: the point the run
            resumes from, where its epochs' points go); None: no continuation.  A stage passes on the
            ``context`` it declares: ``def my_stage(params, data, env, seed, context=None)``.

    Returns:
        BlockOutput: ``env`` passed through, ``policy`` (the final BasePolicy),
        ``extras['evaluation_points']`` (a list of :class:`EvaluationPoint`, in order),
        ``extras['n_steps_total']`` and the bundle's extras.

    Raises:
        ArloValueError: bad loop settings (before learning).
        StageError: learning met or produced NaN or inf.
    """
    with one_torch_thread():
        run, points = _start(params, env, seed, builder, context)
        for point in points:  # a pruner sees every epoch: a resumed run reports the epochs it takes from the store
            if point.epochs >= 1:
                report_epoch(point.epochs, point.policy, env, n_epochs=run.loop["n_epochs"])
        while run.epochs < run.loop["n_epochs"]:
            run.epoch()
            points.append(run.point())
            # the state at this epoch's end is a budget point (see the module docstring); each evaluation
            # point is written once (itemised), not again in every later point
            offer_point(context, run.epochs, {"run": run, "points": itemised(points), "rng": global_rng_states()})
            # a tuner's pruner may stop the trial here (a run-time hook, no part of the key)
            report_epoch(run.epochs, points[-1].policy, env, n_epochs=run.loop["n_epochs"])
        return BlockOutput(obj_name=run.name, env=env, policy=run.policy(),
                           extras={"evaluation_points": points, "n_steps_total": run.counter.steps,
                                   **run.bundle.extras})


def _start(params, env, seed, builder, context=None):
    """``(training, points so far)``: resumed from the engine's budget point (a shorter run's state, from
    ``context``) when it gives
    one, else fresh: the untrained policy's point and, for a replay buffer, the point after its fill.

    A resumed training is the one stored at the end of an epoch (agent, core with its environment, step
    counter, evaluation points) with the global generators set back as they were then; its loop
    settings are this run's (the family key fixes all of them but ``n_epochs``)."""
    resumed = resume_point(context)
    loop = check_loop_params(params, params["block_obj_name"])
    if resumed is not None and resumed.value <= loop["n_epochs"]:
        run, points = resumed.state["run"], list(resumed.state["points"])
        set_global_rng_states(resumed.state["rng"])
        run.loop = loop
        return run, points
    run = _Training(params, env, seed, builder)
    points = [run.point()]
    if run.bundle.initial_replay_size > 0:
        run.fill_replay()
        points.append(run.point())
    return run, points
