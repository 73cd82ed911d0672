"""Common parts of the online model generation blocks (§14.1): the block base class, the learning
loop on MushroomRL's ``Core`` with its learning curve (``dict_of_evals``), and its plot.

The stage of every online block is ``run_online_stage(params, env, seed, builder)`` where
``builder(params, mdp_info, name)`` returns an :class:`AgentBundle` (the MushroomRL agent and how to
read its current policy).  The loop:

1. builds a fresh, seeded environment from the ``EnvSpec`` (its ``info`` is the MDP information:
   no second initialisation step), seeds numpy/torch, sets torch to one thread (restored after);
2. evaluates the untrained policy with the block's ``eval_metric`` (``dict_of_evals[0]``);
3. for agents with a replay buffer, fills it with ``initial_replay_size`` steps (counted in the
   steps) and evaluates again;
4. runs ``n_epochs`` of ``core.learn(n_steps | n_episodes, n_steps_per_fit | n_episodes_per_fit)``,
   evaluating after each; the key is the number of environment steps so far.

A non-finite weight or evaluation raises :class:`arlo_dag.StageError`.
"""

import copy
import os
from dataclasses import dataclass, field

import numpy as np

from arlo_dag import BasePolicy, BlockOutput, Capabilities, Categorical, Integer, ModelGeneration, build_env
from arlo_dag.core.errors import ArloTypeError, ArloValueError, StageError
from arlo_dag.engine.metric import SomeSpecificMetric

from .model_generation_offline import seed_global_generators

__all__ = ["ModelGenerationMushroomOnline", "AgentBundle", "run_online_stage", "plot_dict_of_evals",
           "loop_params", "check_loop_params"]

LOOP_KEYS = ("n_epochs", "n_steps", "n_steps_per_fit", "n_episodes", "n_episodes_per_fit")


@dataclass
class AgentBundle:
    """What a block's builder returns.

    Attributes:
        agent: the MushroomRL agent.
        make_policy (callable): ``make_policy()`` -> (policy, approximator) of the agent's current
            state; the approximator must be picklable (a :class:`~stages.networks.TorchPredictor` or
            a numpy regressor) and fit :meth:`arlo_dag.BasePolicy.greedy_actions`.
        initial_replay_size (int): steps of the initial replay fill (0: no replay buffer).
        weights (callable, None): ``weights()`` -> list of arrays checked for NaN after each epoch.
        extras (dict): anything else worth recording.
    """

    agent: object
    make_policy: object
    initial_replay_size: int = 0
    weights: object = None
    extras: dict = field(default_factory=dict)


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


class _StepCounter:
    """Core's ``callback_step``: counts environment steps across ``learn`` calls."""

    def __init__(self):
        self.steps = 0

    def __call__(self, samples):
        self.steps += len(samples)


def _evaluate(metric, policy, approx, regressor_type, env, name, deterministic):
    out = BlockOutput(obj_name=f"{name}_epoch_output", env=env, verbosity=0,
                      policy=BasePolicy(policy=policy, regressor_type=regressor_type, approximator=approx,
                                        obj_name=f"{name}_policy", verbosity=0))
    if deterministic:
        out.make_policy_deterministic()
    m = copy.deepcopy(metric)
    try:
        mean = m.evaluate(block_res=out, env=env)
    except StageError as exc:
        raise StageError(f"Block '{name}': the evaluation of the policy is not finite: {exc}") from exc
    per_episode = list(m.single_episode_evals) if m.single_episode_evals is not None else [mean]
    if mean is None or not np.isfinite(mean):
        raise StageError(f"Block '{name}': the evaluation of the learnt policy is not finite ({mean!r}): learning "
                         "produced NaN or inf.")
    return per_episode


def _check_weights(bundle, name, when):
    if bundle.weights is None:
        return
    for w in bundle.weights():
        if not np.all(np.isfinite(np.asarray(w, dtype=float))):
            raise StageError(f"Block '{name}': learning produced NaN or inf weights ({when}).")


def _is_nan_failure(exc):
    text = str(exc).lower()
    return any(word in text for word in ("nan", "inf", "invalid values", "must be positive"))


def run_online_stage(params, env, seed, builder):
    """The shared online learning stage (see the module docstring).

    Args:
        params (dict): hyper-parameter values and block settings (``block_obj_name``,
            ``block_regressor_type``, ``block_eval_metric``, ``block_deterministic_output_policy``).
        env (EnvSpec): the environment.
        seed (int): the stage's seed.
        builder (callable): ``builder(params, mdp_info, name) -> AgentBundle``.

    Returns:
        BlockOutput: ``env`` passed through, ``policy`` (a BasePolicy), ``extras['dict_of_evals']``
        ({steps: [per-episode evaluations]}) and ``extras['n_steps_total']``.

    Raises:
        ArloValueError: bad loop settings (before learning).
        StageError: learning produced NaN or inf.
    """
    import torch
    from mushroom_rl.core import Core

    name = params["block_obj_name"]
    loop = check_loop_params(params, name)
    regressor_type = params["block_regressor_type"]
    metric = params.get("block_eval_metric")
    deterministic = bool(params.get("block_deterministic_output_policy", True))
    # a metric that relearns the block itself (requires_block: the rolling time-series one) cannot score
    # one epoch's policy, so such a block records no learning curve
    evaluate = (metric is not None and not isinstance(metric, SomeSpecificMetric)
                and not getattr(metric, "requires_block", False))
    old_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        seed_global_generators(seed)
        mdp = build_env(env, seed)
        bundle = builder(params, mdp.info, name)
        counter = _StepCounter()
        core = Core(bundle.agent, mdp, callback_step=counter)
        dict_of_evals = {}

        def record():
            policy, approx = bundle.make_policy()
            if evaluate:
                dict_of_evals[counter.steps] = _evaluate(metric, policy, approx, regressor_type, env, name,
                                                         deterministic)

        def learn(**kw):
            try:
                core.learn(quiet=True, **kw)
            except (ValueError, RuntimeError, AssertionError) as exc:
                if _is_nan_failure(exc):
                    raise StageError(f"Block '{name}': learning failed on non-finite values: {exc}") from exc
                raise

        record()
        if bundle.initial_replay_size > 0:
            learn(n_steps=bundle.initial_replay_size, n_steps_per_fit=bundle.initial_replay_size)
            _check_weights(bundle, name, "after the initial replay fill")
            record()
        run = {k: loop[k] for k in ("n_steps", "n_steps_per_fit", "n_episodes", "n_episodes_per_fit")
               if loop[k] is not None}
        for epoch in range(loop["n_epochs"]):
            learn(**run)
            _check_weights(bundle, name, f"epoch {epoch}")
            record()
        policy, approx = bundle.make_policy()
        out_policy = BasePolicy(policy=policy, regressor_type=regressor_type, approximator=approx,
                                obj_name=f"{name}_policy")
        output = BlockOutput(obj_name=name, env=env, policy=out_policy,
                             extras={"dict_of_evals": dict_of_evals, "n_steps_total": counter.steps,
                                     **bundle.extras})
        if deterministic:
            output.make_policy_deterministic()
        return output
    finally:
        torch.set_num_threads(old_threads)


def plot_dict_of_evals(dict_of_evals, path, title="Learning curve"):
    """Draw a learning curve: mean and mean ± standard deviation of the evaluations against steps.

    Args:
        dict_of_evals (dict): ``{environment steps: [per-episode evaluations]}``.
        path (str): the HTML file to write (plotly, self-contained: opens offline).
        title (str, 'Learning curve').

    Returns:
        str: ``path``.

    Raises:
        ArloValueError: an empty ``dict_of_evals``.
    """
    import plotly.graph_objects as go

    if not dict_of_evals:
        raise ArloValueError("plot_dict_of_evals: 'dict_of_evals' is empty (nothing was evaluated: was the "
                             "block's eval_metric a SomeSpecificMetric?).")
    steps = sorted(dict_of_evals)
    means = np.array([np.mean(dict_of_evals[s]) for s in steps])
    stds = np.array([np.std(dict_of_evals[s]) for s in steps])
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=steps + steps[::-1], y=list(means + stds) + list((means - stds)[::-1]),
                             fill="toself", line={"width": 0}, name="mean ± std", opacity=0.3))
    fig.add_trace(go.Scatter(x=steps, y=means.tolist(), mode="lines+markers", name="mean"))
    fig.update_layout(title=title, xaxis_title="environment steps", yaxis_title="evaluation")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.write_html(path, include_plotlyjs=True)
    return path


def hp(cls, name, value, owner, **kw):
    """A hyper-parameter named ``name`` for block ``owner`` (Categorical when ``value`` is None)."""
    if value is None and cls is not Categorical:
        cls = Categorical
        kw = {k: v for k, v in kw.items() if k in ("possible_values", "to_mutate")}
    return cls(hp_name=name, current_actual_value=value, obj_name=f"{name}_{owner}", **kw)


def default_loop_params(owner, n_epochs=10, n_steps=None, n_steps_per_fit=None, n_episodes=500,
                        n_episodes_per_fit=50):
    """The reference's loop defaults as hyper-parameters."""
    return {
        "n_epochs": hp(Integer, "n_epochs", n_epochs, owner, range_of_values=[1, 1000]),
        "n_steps": hp(Integer, "n_steps", n_steps, owner, range_of_values=[1, 10**8]),
        "n_steps_per_fit": hp(Integer, "n_steps_per_fit", n_steps_per_fit, owner, range_of_values=[1, 10**6]),
        "n_episodes": hp(Integer, "n_episodes", n_episodes, owner, range_of_values=[1, 10**6]),
        "n_episodes_per_fit": hp(Integer, "n_episodes_per_fit", n_episodes_per_fit, owner,
                                 range_of_values=[1, 10**5]),
    }


class ModelGenerationMushroomOnline(ModelGeneration):
    """Base of the online MushroomRL blocks (§14.1).

    Args:
        eval_metric (Metric): ranks the block and evaluates it after each epoch (``dict_of_evals``).
        obj_name (str); regressor_type (str); seeder (int, 2); algo_params (dict, None: the block's
            defaults); the AbstractUnit arguments;
        deterministic_output_policy (bool, True): make the output policy deterministic (then
            :class:`DiscountedReward` can evaluate it in batch).

    Members:
        dict_of_evals (dict): ``{steps: [per-episode evaluations]}`` of the last :meth:`learn`.
        core, algo_object (None): kept for the reference's interface; the agent and core live only
            inside the stage, so :meth:`save` never stores a replay buffer or a core.
        model: the MushroomRL algorithm class.

    Raises:
        ArloTypeError: ``deterministic_output_policy`` not a bool.
        ArloValueError: a ``regressor_type`` the algorithm does not support, bad loop settings
            (both raised before learning).
    """

    capabilities = Capabilities(online=True, offline=False)
    supported_regressor_types = ("generic_regressor",)
    model = None

    def __init__(self, eval_metric, obj_name, regressor_type="generic_regressor", seeder=2, algo_params=None,
                 log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process",
                 deterministic_output_policy=True):
        if not isinstance(deterministic_output_policy, bool):
            raise ArloTypeError(f"Block '{obj_name}': 'deterministic_output_policy' must be a bool.")
        self.deterministic_output_policy = deterministic_output_policy
        self.core = None
        self.algo_object = None
        self.dict_of_evals = {}
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, regressor_type=regressor_type, seeder=seeder,
                         algo_params=algo_params, log_mode=log_mode, checkpoint_log_path=checkpoint_log_path,
                         verbosity=verbosity, n_jobs=n_jobs, job_type=job_type)
        if regressor_type not in self.supported_regressor_types:
            raise ArloValueError(f"Block '{obj_name}' ({type(self).__name__}): 'regressor_type' must be one of "
                                 f"{self.supported_regressor_types}, got {regressor_type!r}.")

    def set_params(self, new_params):
        """Replace the hyper-parameters; keys missing from ``new_params`` take the block's defaults.

        So ``algo_params={'n_epochs': Integer(...)}`` overrides one default and keeps the others.
        Giving one of ``n_steps`` / ``n_episodes`` (or ``n_steps_per_fit`` / ``n_episodes_per_fit``)
        leaves the other one unset, so the pair stays unambiguous.

        Raises:
            ArloTypeError: ``new_params`` is not a flat dict of HyperParameter objects.
        """
        if not isinstance(new_params, dict):
            return super().set_params(new_params)  # the base raises the clear error
        merged = dict(new_params)
        for a, b in (("n_steps", "n_episodes"), ("n_steps_per_fit", "n_episodes_per_fit")):
            for given, other in ((a, b), (b, a)):
                if given in new_params and other not in new_params:
                    merged[other] = hp(Categorical, other, None, self.obj_name)
        return super().set_params(merged)  # the kinds' base merges the other defaults

    def stage_settings(self):
        return {**super().stage_settings(), "block_eval_metric": self.eval_metric,
                "block_deterministic_output_policy": self.deterministic_output_policy}

    def check_inputs(self, train_data, env):
        super().check_inputs(train_data, env)
        check_loop_params(self.stage_params(), self.obj_name)

    def set_param_values(self, **values):
        """Set the values of some hyper-parameters by name (an arlo_dag convenience).

        A value of a different kind than the current one (``None`` for an Integer, an int for a
        ``Categorical(None)``) gets a new hyper-parameter of the right kind.

        Raises:
            ArloValueError: an unknown name.
        """
        params = self.get_params()
        owner = self.obj_name
        for name, value in values.items():
            if name not in params:
                raise ArloValueError(f"Block '{owner}' has no hyper-parameter '{name}'.")
            old = params[name]
            if isinstance(old, Categorical):
                if name in LOOP_KEYS and value is not None:
                    new = hp(Integer, name, int(value), owner, range_of_values=[1, 10**8])
                elif old.possible_values is None or any(value is v or value == v for v in old.possible_values):
                    new = old.with_value(value)
                else:
                    new = hp(Categorical, name, value, owner)
            else:
                new = hp(Categorical, name, None, owner) if value is None else old.with_value(value)
            params[name] = new
        self.set_params(params)
        return self

    def learn(self, train_data=None, env=None, *, store=None, executor=None, progress=False):
        """Learn on ``env`` (see :meth:`arlo_dag.Block.learn`); also sets :attr:`dict_of_evals`."""
        output = super().learn(train_data=train_data, env=env, store=store, executor=executor, progress=progress)
        self.dict_of_evals = dict(output.extras.get("dict_of_evals", {}))
        return output

    def update_dict_of_evals(self, current_epoch, single_episodes_eval, env=None):
        """Record ``single_episodes_eval`` under ``current_epoch`` (steps so far); the stage does this."""
        self.dict_of_evals[int(current_epoch)] = list(single_episodes_eval)

    def plot_dict_of_evals(self, path=None, dict_of_evals=None):
        """Write the learning curve as an HTML file (see :func:`plot_dict_of_evals`).

        Args:
            path (str, None): default ``<checkpoint_log_path or cwd>/<obj_name>_dict_of_evals.html``.
            dict_of_evals (dict, None): default :attr:`dict_of_evals` (in a pipeline, pass
                ``output.extras['dict_of_evals']``).

        Returns:
            str: the path written.
        """
        if path is None:
            path = os.path.join(self.checkpoint_log_path or os.getcwd(), f"{self.obj_name}_dict_of_evals.html")
        return plot_dict_of_evals(self.dict_of_evals if dict_of_evals is None else dict_of_evals, path,
                                  title=f"{type(self).__name__} '{self.obj_name}'")

    def _save_copy(self):
        new = copy.copy(self)
        new.core = None
        new.algo_object = None
        new.last_run = None
        return new

    def analyse(self):
        raise NotImplementedError("analyse() is not implemented in the reference either.")
