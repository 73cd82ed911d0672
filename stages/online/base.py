"""Common parts of the online model generation blocks: the block base class, the evaluation
node that turns the training's stored policies into the learning curve (``dict_of_evals``), and its
plot.

An online block contributes two nodes to a plan (:meth:`ModelGenerationMushroomOnline.plan_nodes`):

- ``<i>:<name>/train`` runs the block's stage (:func:`stages.online.loop.run_online_training`):
  its params are the hyper-parameters and settings, never the metric; it stores the policy at each
  point where ARLO evaluates (untrained, after the replay fill, after each epoch);
- ``<i>:<name>`` (the block's output) runs :func:`online_evaluation_stage`: its params are the
  block's ``eval_metric``; it evaluates every stored policy and outputs the final policy with
  ``extras['dict_of_evals']``.

So swapping the metric re-runs only the evaluation, and the training is a store hit.
"""

import copy
import importlib
import os

import numpy as np

from arlo_dag import BlockOutput, Capabilities, Categorical, Integer, ModelGeneration, stage
from arlo_dag.core.errors import ArloTypeError, ArloValueError, StageError
from arlo_dag.engine.continuation import offer_point, resume_point
from arlo_dag.engine.dag import NodeSpec

from ..common.budget_state import global_rng_states, set_global_rng_states
from .loop import LOOP_KEYS, check_loop_params

__all__ = ["ModelGenerationMushroomOnline", "online_evaluation_stage", "plot_dict_of_evals", "scores_policies"]


def scores_policies(metric):
    """True when ``metric`` can score one stored policy (so the block records a learning curve).

    A placeholder (``can_evaluate`` False: :class:`~arlo_dag.SomeSpecificMetric`) cannot, nor a
    metric that relearns the block itself (``requires_block``: the rolling time-series one).
    """
    return (metric is not None and getattr(metric, "can_evaluate", True)
            and not getattr(metric, "requires_block", False))


def _evaluate(metric, policy, env, name):
    """The per-episode evaluations of one stored policy (a copy is evaluated: its generators start fresh)."""
    out = BlockOutput(obj_name=f"{name}_epoch_output", env=env, verbosity=0, policy=copy.deepcopy(policy))
    m = copy.deepcopy(metric)
    try:
        mean = m.evaluate(block_res=out, env=env)
    except StageError as exc:
        raise StageError(f"Block '{name}': the evaluation of the policy is not finite: {exc}") from exc
    if mean is None or not np.isfinite(mean):
        raise StageError(f"Block '{name}': the evaluation of the learnt policy is not finite ({mean!r}): learning "
                         "produced NaN or inf.")
    return list(m.single_episode_evals) if m.single_episode_evals is not None else [mean]


@stage(version="1")
def online_evaluation_stage(params, data, env, seed, context=None):
    """An online block's evaluation node: ``dict_of_evals`` from the training node's stored policies.

    Args:
        params (dict): ``metric`` (the block's ``eval_metric``), ``block_obj_name`` and ``upstream``
            (the training node's BlockOutput, injected by the engine).
        data: unused; env (EnvSpec): the environment the policies are evaluated on; seed: unused
            (every metric seeds its episodes from its own ``seeder``).
        context (StageContext, None): its budget continuation (the evaluations of a run with fewer epochs).

    Returns:
        BlockOutput: ``env``, the final ``policy``, ``extras['dict_of_evals']`` (``{steps:
        [per-episode evaluations]}``, empty when the metric cannot score a policy, see
        :func:`scores_policies`) and the training's other extras (``n_steps_total``...).

    Raises:
        StageError: an evaluation is NaN or inf.
    """
    upstream, metric, name = params["upstream"], params["metric"], params["block_obj_name"]
    extras = dict(upstream.extras)
    points = extras.pop("evaluation_points")
    dict_of_evals, done = {}, -1
    resumed = resume_point(context)  # continuing a shorter run: the evaluations up to an epoch, from a run with fewer epochs
    if resumed is not None:
        dict_of_evals, done = dict(resumed.state["evals"]), resumed.value
        set_global_rng_states(resumed.state["rng"])
    if scores_policies(metric):
        for point in points:
            if point.epochs <= done:
                continue
            dict_of_evals[point.steps] = _evaluate(metric, point.policy, env, name)
            if point.epochs >= 1:  # one point per epoch after the first: each a budget point
                offer_point(context, point.epochs, {"evals": dict_of_evals, "rng": global_rng_states()})
    return BlockOutput(obj_name=name, env=env, policy=upstream.policy,
                       extras={"dict_of_evals": dict_of_evals, **extras})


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


def hp_table(owner, rows):
    """The hyper-parameters of block ``owner`` that ``rows`` lists, in its order.

    Args:
        owner (str): the block's name (each hyper-parameter's ``obj_name`` is ``<name>_<owner>``).
        rows (dict): ``{name: (cls, value)}`` or ``{name: (cls, value, values)}``, ``values`` being the
            ``range_of_values`` of an Integer or Real and the ``possible_values`` of a Categorical; each row
            is built by :func:`hp` (a None value gives a Categorical).
    """
    table = {}
    for name, (cls, value, *values) in rows.items():
        kw = {("possible_values" if cls is Categorical else "range_of_values"): values[0]} if values else {}
        table[name] = hp(cls, name, value, owner, **kw)
    return table


def default_loop_params(owner, n_epochs=10, n_steps=None, n_steps_per_fit=None, n_episodes=500,
                        n_episodes_per_fit=50):
    """The reference's loop defaults as hyper-parameters."""
    return hp_table(owner, {
        "n_epochs": (Integer, n_epochs, [1, 1000]),
        "n_steps": (Integer, n_steps, [1, 10**8]),
        "n_steps_per_fit": (Integer, n_steps_per_fit, [1, 10**6]),
        "n_episodes": (Integer, n_episodes, [1, 10**6]),
        "n_episodes_per_fit": (Integer, n_episodes_per_fit, [1, 10**5]),
    })


def online_defaults(owner, rows):
    """The default hyper-parameters of an online block: those of ``rows`` (see :func:`hp_table`), then the
    loop settings (:func:`default_loop_params`)."""
    return {**hp_table(owner, rows), **default_loop_params(owner)}


class ModelGenerationMushroomOnline(ModelGeneration):
    """Base of the online MushroomRL blocks.

    Args:
        eval_metric (Metric): ranks the block and evaluates it at each evaluation point
            (``dict_of_evals``); it is the evaluation node's param, not the training's.
        obj_name (str); regressor_type (str); seeder (int, 2); algo_params (dict, None: the block's
            defaults);
        deterministic_output_policy (bool, True): make the output policy deterministic (then
            :class:`DiscountedReward` can evaluate it in batch).
        the other unit arguments (``log_mode``, ``checkpoint_log_path``, ``verbosity``, ``n_jobs``,
            ``job_type``) by keyword, passed on as ``**unit_args``.

    Members:
        dict_of_evals (dict): ``{steps: [per-episode evaluations]}`` of the last run containing the
            block (its :meth:`learn` or a pipeline's).
        core, algo_object (None): kept for the reference's interface; the agent and core live only
            inside the training stage, so :meth:`save` never stores a replay buffer or a core.
        model: the MushroomRL algorithm class, which the class attribute ``model_path``
            (``'module.Class'``) names; it is imported by the constructor (without a ``model_path``, the
            class attribute ``model``, None by default).

    Budget points (``n_epochs`` is the budget): after each epoch the training node stores the least
    that continues bitwise, the whole training state: the agent (its networks and target networks, the
    optimisers' moments, the replay memory, exploration schedules and counters), the environment with
    its generator, the step counter and the global generators (:mod:`stages.online.loop`); the replay
    memory is written without its empty slots and the evaluation points so far each once, as their own
    entries.  The evaluation node stores the evaluations so far and the generators.  Each block's
    docstring names what its agent adds.

    A block of your own subclasses this with a ``stage_function`` (its training: usually
    ``run_online_training(params, env, seed, builder)`` of :mod:`stages.online.loop`) and a
    ``default_algo_params()`` holding the loop settings (:func:`default_loop_params`); CONTRIBUTING.md
    shows the smallest one.

    Raises:
        ArloTypeError: ``deterministic_output_policy`` not a bool; a subclass that defines no
            ``stage_function``, or whose ``default_algo_params()`` lacks a loop setting (the message
            names what to implement; raised at construction).
        ArloValueError: a ``regressor_type`` the algorithm does not support, bad loop settings
            (both raised before learning).
    """

    capabilities = Capabilities(online=True, offline=False)
    supported_regressor_types = ("generic_regressor",)
    # n_epochs is the budget: a run continues from a stored run with fewer epochs (the state at each
    # epoch's end, see the class docstring); a block whose continuation cannot equal a run from scratch
    # sets budget_params = () and COMPATIBILITY.md says why
    budget_params = ("n_epochs",)
    model = None
    model_path = None  # the MushroomRL algorithm class, "module.Class": the constructor imports it as ``model``

    def __init__(self, eval_metric, obj_name, regressor_type="generic_regressor", seeder=2, algo_params=None,
                 deterministic_output_policy=True, **unit_args):
        if not isinstance(deterministic_output_policy, bool):
            raise ArloTypeError(f"Block '{obj_name}': 'deterministic_output_policy' must be a bool.")
        self.deterministic_output_policy = deterministic_output_policy
        self.model = self._model_class()
        self.core = None
        self.algo_object = None
        self.dict_of_evals = {}
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, regressor_type=regressor_type, seeder=seeder,
                         algo_params=algo_params, **unit_args)
        if regressor_type not in self.supported_regressor_types:
            raise ArloValueError(f"Block '{obj_name}' ({type(self).__name__}): 'regressor_type' must be one of "
                                 f"{self.supported_regressor_types}, got {regressor_type!r}.")

    @classmethod
    def _model_class(cls):
        """The class ``model_path`` names, imported only when a block is made (without one: the class's ``model``)."""
        if cls.model_path is None:
            return cls.model
        module, _, name = cls.model_path.rpartition(".")
        return getattr(importlib.import_module(module), name)

    def undefined_algorithm(self):
        """What an online block's class still has to implement (see
        :meth:`arlo_dag.blocks.kinds._BlockKind.undefined_algorithm`): its ``stage_function`` (the
        training node's stage) and a ``default_algo_params()`` with the five loop settings."""
        if self.stage_function is None:
            return ("its class defines no algorithm. A ModelGenerationMushroomOnline subclass sets the "
                    "class attribute 'stage_function = staticmethod(my_stage)', where my_stage(params, data, env, "
                    "seed) trains on env and returns a BlockOutput (for a MushroomRL agent: 'return "
                    "run_online_training(params, env, seed, build_my_agent)' from stages.online.loop, "
                    "build_my_agent(params, mdp_info, name) returning an AgentBundle), and defines "
                    "default_algo_params() returning its hyper-parameters with the loop settings "
                    f"{list(LOOP_KEYS)} (stages.online.base.default_loop_params(obj_name) gives them). "
                    "CONTRIBUTING.md shows the smallest working online block.")
        missing = [k for k in LOOP_KEYS if k not in self.default_algo_params()]
        if missing:
            return (f"its default_algo_params() lacks the loop setting(s) {missing}, which every online block's "
                    "training reads: add **stages.online.base.default_loop_params(self.obj_name) (or your own "
                    "Integer hyper-parameters under those names) to the dict it returns.")
        return None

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
        """The block settings of the training node (the metric is the evaluation node's)."""
        return {**super().stage_settings(), "block_deterministic_output_policy": self.deterministic_output_policy}

    def plan_nodes(self, ctx):
        """Two nodes: ``train`` (the block's stage on its params) and the evaluation node (the block's
        output: :func:`online_evaluation_stage` with the block's ``eval_metric``).

        Args:
            ctx (PlanContext): unused (an online block always trains on the entering environment).
        """
        return [NodeSpec(name="train", fn=self.stage_function, params=self.stage_params(), seed=self.seeder),
                NodeSpec(name="", fn=online_evaluation_stage, upstream="train", inject_upstream=True,
                         params={"metric": self.eval_metric, "block_obj_name": self.obj_name}, seed=self.seeder)]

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

    def take_output(self, output):
        """Keep the learning curve of a run containing this block (its own ``learn()`` or a pipeline's)."""
        self.dict_of_evals = {}
        for steps, evals in output.extras.get("dict_of_evals", {}).items():
            self.update_dict_of_evals(steps, evals)

    def update_dict_of_evals(self, current_epoch, single_episodes_eval, env=None):
        """Record ``single_episodes_eval`` under ``current_epoch`` (steps so far); :meth:`take_output`
        calls it for every point of the evaluation node's ``dict_of_evals``."""
        self.dict_of_evals[int(current_epoch)] = list(single_episodes_eval)

    def plot_dict_of_evals(self, path=None, dict_of_evals=None):
        """Write the learning curve as an HTML file (see :func:`plot_dict_of_evals`).

        Args:
            path (str, None): default ``<checkpoint_log_path or cwd>/<obj_name>_dict_of_evals.html``.
            dict_of_evals (dict, None): default :attr:`dict_of_evals`.

        Returns:
            str: the path written.
        """
        if path is None:
            path = os.path.join(self.checkpoint_log_path or os.getcwd(), f"{self.obj_name}_dict_of_evals.html")
        return plot_dict_of_evals(self.dict_of_evals if dict_of_evals is None else dict_of_evals, path,
                                  title=f"{type(self).__name__} '{self.obj_name}'")

    def _save_copy(self):
        new = copy.copy(self)
        new.last_run = None  # the run's outputs (every stored policy) stay in the store
        return new

    def analyse(self):
        raise NotImplementedError("analyse() is not implemented in the reference either.")
