"""Feature selection algorithms behind the feature engineering blocks.

- :func:`recursive_feature_selection`: RFS, recursive selection with a regressor's
  ``feature_importances_`` (reward first, then the next-state variables of the selected states).
- :func:`mixed_mutual_info_forward_fs`: forward selection by conditional mutual information with
  the mixed k-NN estimator of Gao et al. (NeurIPS 2017), as used by Beraha et al.,
  "Feature Selection via Mutual Information: New Theoretical Insights" (arXiv 1907.07384).

Both are plain functions of arrays; they read nothing global.
"""

import copy

import numpy as np
from scipy.special import digamma

__all__ = ["recursive_feature_selection", "mixed_mutual_info_forward_fs", "mixed_mutual_information",
           "mixed_conditional_mutual_information"]


# -- RFS --------------------------------------------------------------------------------------------------
def _importances(selector, features, target):
    model = copy.deepcopy(selector)
    model.fit(features, target)
    imp = np.asarray(model.feature_importances_, dtype=float)
    total = imp.sum()
    return imp / total if total > 0 else imp


def recursive_feature_selection(states, actions, rewards, next_states, feature_selector, threshold=0.1,
                                n_recursions=100, select_actions=True):
    """Recursive feature selection for RL (Castelletti et al.; ARLO's ``FeatureEngineeringRFS``).

    A copy of ``feature_selector`` is fitted with the current state and action as features and the
    reward as target; the state (and action) variables whose normalised importance exceeds
    ``threshold`` are selected.  Then, for every selected state variable not yet explained, a copy is
    fitted with that variable's next value as target; the state variables it needs are selected in
    turn.  A variable is explained when it has been used as a target; the procedure stops when every
    selected variable is explained or after ``n_recursions`` fits of next-state targets.

    Args:
        states, next_states (ndarray): ``(n, d_s)``; actions (ndarray): ``(n, d_a)``; rewards: ``(n,)``.
        feature_selector: a regressor with ``fit`` and ``feature_importances_`` (e.g. XGBRegressor).
        threshold (float, 0.1): minimum normalised importance of a selected variable.
        n_recursions (int, 100): maximum number of next-state fits.
        select_actions (bool, True): also report the important action variables.

    Returns:
        tuple: ``(selected_state_features, selected_action_features, n_fits)``: sorted lists of
        indices (either may be empty) and how many regressors were fitted.
    """
    states = np.asarray(states, dtype=float).reshape(len(states), -1)
    actions = np.asarray(actions, dtype=float).reshape(len(actions), -1)
    next_states = np.asarray(next_states, dtype=float).reshape(len(next_states), -1)
    d_s = states.shape[1]
    features = np.concatenate([states, actions], axis=1)
    imp = _importances(feature_selector, features, np.asarray(rewards, dtype=float).ravel())
    selected_states = {int(j) for j in np.where(imp[:d_s] > threshold)[0]}
    selected_actions = {int(j) for j in np.where(imp[d_s:] > threshold)[0]}
    not_explained = sorted(selected_states)
    explained, count = set(), 0
    while not_explained and count < int(n_recursions):
        target = not_explained.pop(0)
        if target in explained:
            continue
        explained.add(target)
        count += 1
        imp = _importances(feature_selector, features, next_states[:, target])
        needed = {int(j) for j in np.where(imp[:d_s] > threshold)[0]}
        selected_actions |= {int(j) for j in np.where(imp[d_s:] > threshold)[0]}
        if needed == {target}:
            continue  # explained by its own previous value alone
        for j in sorted(needed - selected_states):
            selected_states.add(j)
        for j in sorted(needed - explained):
            if j not in not_explained:
                not_explained.append(j)
    return sorted(selected_states), (sorted(selected_actions) if select_actions else []), count + 1


# -- mixed k-NN (conditional) mutual information -------------------------------------------------------------
def _standardise(x):
    x = np.asarray(x, dtype=float).reshape(len(x), -1)
    std = x.std(axis=0)
    std[std == 0] = 1.0
    return (x - x.mean(axis=0)) / std


def _counts_within(points, radius):
    """For each point, how many points (itself included) lie closer than ``radius`` (max-norm).

    Strictly closer when the radius is positive (as KSG and Frenzel-Pompe count), at distance 0
    when it is 0 (ties of discrete values, as Gao et al. count).
    """
    from sklearn.neighbors import KDTree  # imported when a selection runs

    tree = KDTree(points, metric="chebyshev")
    r = np.where(radius > 0, np.nextafter(radius, 0), 0.0)
    return tree.query_radius(points, r, count_only=True).astype(float)


def _knn_radius_and_k(joint, k):
    """The max-norm distance to the k-th neighbour and Gao's k~ (ties at distance 0 counted)."""
    n = len(joint)
    k = int(min(k, n - 1))
    from sklearn.neighbors import KDTree

    tree = KDTree(joint, metric="chebyshev")
    dist, _ = tree.query(joint, k=k + 1)
    rho = dist[:, k]
    k_tilde = np.full(n, float(k))
    zero = rho == 0
    if zero.any():
        k_tilde[zero] = tree.query_radius(joint[zero], 0.0, count_only=True) - 1.0
    return rho, k_tilde


def mixed_mutual_information(x, y, k=5):
    """Gao et al.'s k-NN estimate of I(X; Y) for continuous, discrete or mixed variables (nats).

    ``1/N sum_i [psi(k~_i) + psi(N) - psi(n_x,i) - psi(n_y,i)]`` where ``rho_i`` is the max-norm
    distance to the k-th neighbour in the joint space, ``k~_i`` is k (or the number of ties when
    ``rho_i`` is 0) and ``n_x,i``, ``n_y,i`` count the points closer than ``rho_i`` in each marginal (itself
    included; ties at 0 when ``rho_i`` is 0).  Gao et al. write ``log``; the digamma form (as in KSG) has less small-count bias.
    """
    x, y = _standardise(x), _standardise(y)
    n = len(x)
    rho, k_tilde = _knn_radius_and_k(np.concatenate([x, y], axis=1), k)
    n_x, n_y = _counts_within(x, rho), _counts_within(y, rho)
    return float(np.mean(digamma(k_tilde) + digamma(n) - digamma(n_x) - digamma(n_y)))


def mixed_conditional_mutual_information(x, y, z=None, k=5):
    """The mixed k-NN estimate of I(X; Y | Z) (nats); with ``z`` None it is I(X; Y).

    ``1/N sum_i [psi(k~_i) - psi(n_xz,i) - psi(n_yz,i) + psi(n_z,i)]`` with the neighbourhoods taken
    in the joint space (X, Y, Z) under the max-norm, as in Gao et al.'s estimator.
    """
    if z is None or np.asarray(z).size == 0:
        return mixed_mutual_information(x, y, k)
    x, y, z = _standardise(x), _standardise(y), _standardise(z)
    rho, k_tilde = _knn_radius_and_k(np.concatenate([x, y, z], axis=1), k)
    n_xz = _counts_within(np.concatenate([x, z], axis=1), rho)
    n_yz = _counts_within(np.concatenate([y, z], axis=1), rho)
    n_z = _counts_within(z, rho)
    return float(np.mean(digamma(k_tilde) - digamma(n_xz) - digamma(n_yz) + digamma(n_z)))


def mixed_mutual_info_forward_fs(features, target, threshold=0.1, k=5, n_jobs=1):
    """Forward feature selection by conditional mutual information (Beraha et al., arXiv 1907.07384).

    Starting from no feature, each step adds the feature ``j`` that maximises
    ``I(X_j; Y | X_selected)``; it stops when that best score is below ``threshold`` (the remaining
    features add less than ``threshold`` nats of information about the target) or when every feature
    is selected.

    Args:
        features (ndarray): ``(n, d)``, the current state.
        target (ndarray): ``(n, m)``, the next state and the reward.
        threshold (float, 0.1): minimum conditional mutual information (nats) of a selected feature.
        k (int, 5): neighbours of the k-NN estimator.
        n_jobs (int, 1): the candidates of a step are scored in parallel over this many processes.

    Returns:
        tuple: ``(sorted_ids, scores)``: the selected feature indices in selection order and the
        conditional mutual information each added.
    """
    features = np.asarray(features, dtype=float).reshape(len(features), -1)
    target = np.asarray(target, dtype=float).reshape(len(target), -1)
    remaining = list(range(features.shape[1]))
    selected, scores = [], []
    while remaining:
        z = features[:, selected] if selected else None
        if n_jobs > 1 and len(remaining) > 1:
            from joblib import Parallel, delayed

            cmi = Parallel(n_jobs=min(n_jobs, len(remaining)))(
                delayed(mixed_conditional_mutual_information)(features[:, [j]], target, z, k) for j in remaining)
        else:
            cmi = [mixed_conditional_mutual_information(features[:, [j]], target, z, k) for j in remaining]
        best = int(np.argmax(cmi))
        if cmi[best] < threshold:
            break
        selected.append(remaining.pop(best))
        scores.append(float(cmi[best]))
    return selected, scores
