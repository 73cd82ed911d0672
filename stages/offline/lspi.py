"""Least-Squares Policy Iteration: :class:`ModelGenerationMushroomOfflineLSPI`, its stage, its
features and MushroomRL's LSPI with a bound on its iterations."""

import copy

import numpy as np

from arlo_dag import Capabilities, Categorical, Integer, Real, stage
from arlo_dag.core.errors import ArloValueError

from ..common.approximators import BASIS_TYPES, FeaturesApproximator, build_features
from .base import (
    OFFLINE_REGRESSOR_TYPES,
    ModelGenerationMushroomOffline,
    q_approximator_params,
    q_policy_output,
    start_q_stage,
)

__all__ = ["ModelGenerationMushroomOfflineLSPI", "lspi_stage", "lspi_features", "make_bounded_lspi"]


def lspi_features(params, data):
    """The LSPI features for ``data``'s states (see :func:`stages.common.approximators.build_features`).

    Box observations: the bounds are the smallest box holding every state and next state of the
    dataset (observation spaces are often unbounded); Discrete observations: one-hot features.
    """
    from arlo_dag.core.spaces import is_discrete

    if is_discrete(data.observation_space):
        return build_features(None, 1, None, None, discrete_n=int(data.observation_space.n))
    states = np.concatenate([data.get_states(), data.get_next_states()]).reshape(2 * len(data), -1)
    return build_features(params["basis"], params["n_basis_per_dim"], states.min(axis=0), states.max(axis=0))


def make_bounded_lspi(max_iterations, context=None):
    """MushroomRL's ``LSPI`` with at most ``max_iterations`` policy iterations.

    MushroomRL's LSPI iterates until the weights change by less than ``epsilon``; with function
    approximation the greedy policies may cycle and that loop never ends.  This subclass runs the
    same iteration (LSTD-Q on the greedy next actions, ``pinv`` when the matrix is singular; unlike
    MushroomRL, absorbing next states contribute no future value, as LSTD-Q requires) and
    stops after ``max_iterations`` as well.  The features are computed once, in batch.

    With the stage's ``context``, each iteration's weights are a budget point of ``max_iterations``: the
    fit resumes from the point the engine gives and offers its own.
    """
    from mushroom_rl.algorithms.value import LSPI
    from mushroom_rl.features import get_action_features
    from mushroom_rl.utils.dataset import parse_dataset

    from arlo_dag.engine.continuation import offer_point, resume_point

    class BoundedLSPI(LSPI):
        def fit(self, dataset, **info):
            state, action, reward, next_state, absorbing, _ = parse_dataset(dataset)
            phi_state, phi_next_state = self.phi(state), self.phi(next_state)
            n_actions = self.mdp_info.action_space.n
            phi_state_action = get_action_features(phi_state, action, n_actions)
            self.n_fit_iterations = 0
            norm = np.inf
            point = resume_point(context)  # the weights after point.value iterations
            if point is not None:
                self.approximator.set_weights(point.state["w"])
                norm, self.n_fit_iterations = point.state["norm"], point.value
            while norm > self._epsilon() and self.n_fit_iterations < max_iterations:
                q = self.approximator.predict(phi_next_state)
                if np.any(absorbing):
                    q *= 1 - absorbing.reshape(-1, 1)
                next_action = np.argmax(q, axis=1).reshape(-1, 1)
                phi_next = get_action_features(phi_next_state, next_action, n_actions)
                # absorbing next states have no future value
                phi_next = phi_next * (1 - absorbing.reshape(-1, 1))
                a_mat = phi_state_action.T.dot(phi_state_action - self.mdp_info.gamma * phi_next)
                b_vec = phi_state_action.T.dot(reward).reshape(-1, 1)
                old_w = self.approximator.get_weights()
                if np.linalg.matrix_rank(a_mat) == a_mat.shape[1]:
                    w = np.linalg.solve(a_mat, b_vec).ravel()
                else:
                    w = np.linalg.pinv(a_mat).dot(b_vec).ravel()
                self.approximator.set_weights(w)
                norm = np.linalg.norm(w - old_w)
                self.n_fit_iterations += 1
                offer_point(context, self.n_fit_iterations, {"w": w, "norm": norm})

    return BoundedLSPI


@stage(version="1")
def lspi_stage(params, data, env, seed, context=None):
    """Least-Squares Policy Iteration (MushroomRL's ``LSPI``) on features of ``data``'s states.

    ``params``: 'policy', 'epsilon' (termination threshold on the weights' change),
    'max_iterations', 'basis', 'n_basis_per_dim'.  The policy and approximator of the output act on raw states (a
    :class:`~stages.common.approximators.FeaturesApproximator` carries the features).

    Raises:
        StageError: NaN/inf in the data or in the learnt Q-function.
    """
    name = start_q_stage(params, data, seed, "LSPI")
    LSPI = make_bounded_lspi(int(params["max_iterations"]), context)
    features, size = lspi_features(params, data)
    n_actions = int(data.action_space.n)
    out_shape = (1,) if params["block_regressor_type"] == "action_regressor" else (n_actions,)
    if params["block_regressor_type"] not in OFFLINE_REGRESSOR_TYPES:
        q_approximator_params(params["block_regressor_type"], data, name)  # raises the clear error
    approx_params = {"input_shape": (size,), "output_shape": out_shape, "n_actions": n_actions}
    agent = LSPI(data.info, copy.deepcopy(params["policy"]), approximator_params=approx_params,
                 epsilon=float(params["epsilon"]), features=features)
    with np.errstate(all="ignore"):
        agent.fit(data.dataset)
    q_function = FeaturesApproximator(features, agent.approximator)
    policy = copy.deepcopy(params["policy"])
    policy.set_q(q_function)
    return q_policy_output(name, "LSPI", params["block_regressor_type"], policy, q_function, data, env)


class ModelGenerationMushroomOfflineLSPI(ModelGenerationMushroomOffline):
    """Least-Squares Policy Iteration on linear features of the state.

    Args:
        algo_params (dict, None): flat dict of hyper-parameters; default ``policy`` EpsGreedy(0),
            ``epsilon`` 1e-2 (as the reference), ``max_iterations`` 50 (policy iterations at most:
            MushroomRL's loop alone may never end when greedy policies cycle), and — MushroomRL's LSPI needs features, which the
            reference leaves unset — ``basis`` 'gaussian_rbf' (Categorical of 'gaussian_rbf',
            'polynomial', 'tiles', 'identity') with ``n_basis_per_dim`` 5 (Integer in [1, 20]):
            5 Gaussian RBF centres per state dimension on the box spanned by the dataset's states,
            plus a constant.  Discrete observation spaces get one-hot features.  Keep
            ``n_basis_per_dim ** state_dim`` small: it is the number of features per action.
        regressor_type (str, 'action_regressor'): one linear model per action; 'q_regressor': one
            linear model with an output per action (same fit).
        n_train_samples (Integer, None): see :class:`ModelGenerationMushroomOffline`.

    Budget points (``max_iterations`` is the budget: a larger cap continues from a stored smaller one):
    after policy iteration ``k``, the linear weights (one float per feature and action) and the last
    change of the weights (the stopping test), nothing else: an iteration reads only the previous weights
    (LSTD-Q on the dataset's fixed features; no random generator is drawn), and the weights at ``k`` are
    also the result of a run capped at ``k``, so such a point serves its own budget too.

    Raises:
        ArloValueError: 'generic_regressor' or an unknown ``regressor_type``.
        CapabilityError (at learn): Box action spaces or an online pipeline.
    """

    capabilities = Capabilities(online=False, offline=True, box_actions=False)
    stage_function = staticmethod(lspi_stage)
    positive_int_params = ("max_iterations", "n_basis_per_dim")
    budget_params = ("max_iterations",)  # a larger cap continues from a stored smaller one (see the docstring)

    def default_algo_params(self):
        from mushroom_rl.policy import EpsGreedy  # imported when the defaults are built, not with the library
        from mushroom_rl.utils.parameters import Parameter

        hp = self._hp
        return {
            "policy": hp(Categorical, "policy", EpsGreedy(epsilon=Parameter(value=0))),
            "epsilon": hp(Real, "epsilon", 1e-2, range_of_values=[1e-6, 1.0]),
            "max_iterations": hp(Integer, "max_iterations", 50, range_of_values=[1, 1000]),
            "basis": hp(Categorical, "basis", "gaussian_rbf", possible_values=list(BASIS_TYPES)),
            "n_basis_per_dim": hp(Integer, "n_basis_per_dim", 5, range_of_values=[1, 20]),
        }

    def check_inputs(self, train_data, env):
        super().check_inputs(train_data, env)
        basis = self.algo_params.get("basis")
        if basis is not None and basis.current_actual_value not in BASIS_TYPES:
            raise ArloValueError(f"Block '{self.obj_name}' (LSPI): 'basis' must be one of {BASIS_TYPES}, got "
                                 f"{basis.current_actual_value!r}.")
