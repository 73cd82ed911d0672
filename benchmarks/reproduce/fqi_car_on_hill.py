"""Reproduction (a): FQI on CarOnHill, evaluated from Ernst et al.'s 289 starting states.

    nice -n 15 python benchmarks/reproduce/fqi_car_on_hill.py --seeds 5

The reference is MushroomRL's CarOnHill FQI example (its test, seeds 0-2: 0.25-0.29): CarOnHill
(horizon 100, gamma 0.95), 1,000 episodes of a uniform random policy from the fixed start
(-0.5, 0), FQI with 50 extra-trees (min_samples_split 5, min_samples_leaf 2), 20 iterations,
one regressor per action, the greedy policy evaluated by the mean discounted return from the
17 x 17 grid of starts.  Here the same settings run as our blocks in an ``OfflineRLPipeline``:
``DataGenerationRandomUniformPolicy`` -> ``ModelGenerationMushroomOfflineFQI``, evaluated by
``GridStartsDiscountedReward``.  Our data block collects a number of samples, not episodes:
55,000 samples is 1,000 random episodes (measured: 54.97 ± 0.50 steps per episode over 3,000
random episodes, so 1,000 episodes are 54,972 ± 874 samples).

Each seed is its own pipeline run through the store (every block's seeder = the seed), so a
killed run, rerun, serves the finished seeds from the store and reruns only the others.
Writes ``out/fqi_car_on_hill.json`` and ``out/fqi_car_on_hill_grid.html`` (the return from each
start, mean over seeds, and the score of each seed).
"""

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import (  # noqa: E402
    OUT_DIR,
    base_parser,
    command_line,
    print_comparison,
    seconds_since,
    summarise,
    write_result,
)
from mushroom_rl.policy import EpsGreedy  # noqa: E402
from mushroom_rl.utils.parameters import Parameter  # noqa: E402
from sklearn.ensemble import ExtraTreesRegressor  # noqa: E402

from arlo_dag import Categorical, Integer, OfflineRLPipeline  # noqa: E402
from stages import (  # noqa: E402
    BaseCarOnHill,
    DataGenerationRandomUniformPolicy,
    GridStartsDiscountedReward,
    ModelGenerationMushroomOfflineFQI,
)

REFERENCE = (0.25, 0.29)
REFERENCE_TEXT = "0.25-0.29 (MushroomRL's CarOnHill FQI example, seeds 0-2)"
N_SAMPLES = 55_000  # = 1,000 random episodes (see the module docstring)


def _hp(cls, name, value):
    return cls(hp_name=name, current_actual_value=value, obj_name=name)


def make_pipeline(seed, metric, n_samples=N_SAMPLES, n_estimators=50, n_iterations=20):
    """The offline pipeline of one seed: random data -> FQI (MushroomRL's example settings)."""
    data = DataGenerationRandomUniformPolicy(eval_metric=metric, obj_name="random_data", seeder=seed, verbosity=0,
                                             algo_params={"n_samples": _hp(Integer, "n_samples", n_samples)})
    fqi = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi", seeder=seed, verbosity=0, algo_params={
        "policy": _hp(Categorical, "policy", EpsGreedy(epsilon=Parameter(value=0.0))),
        "approximator": _hp(Categorical, "approximator", ExtraTreesRegressor),
        "n_iterations": _hp(Integer, "n_iterations", n_iterations),
        "n_estimators": _hp(Integer, "n_estimators", n_estimators),
        "min_samples_split": _hp(Integer, "min_samples_split", 5),
        "min_samples_leaf": _hp(Integer, "min_samples_leaf", 2)})
    return OfflineRLPipeline(list_of_block_objects=[data, fqi], eval_metric=metric, obj_name=f"fqi_coh_seed{seed}",
                             seeder=seed, verbosity=0)


def write_grid_html(path, metric, per_seed_returns, scores):
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    starts = metric.starting_states()
    mean = np.mean(per_seed_returns, axis=0).reshape(metric.n_points)
    fig = make_subplots(rows=1, cols=2, subplot_titles=("discounted return from each start (mean over seeds)",
                                                        "score (mean over the 289 starts) of each seed"))
    fig.add_trace(go.Heatmap(x=np.unique(starts[:, 1]), y=np.unique(starts[:, 0]), z=mean, colorscale="RdBu",
                             zmin=-1, zmax=1, colorbar={"x": 0.45}), row=1, col=1)
    seeds = sorted(scores)
    fig.add_trace(go.Bar(x=[str(s) for s in seeds], y=[scores[s] for s in seeds], name="ours"), row=1, col=2)
    fig.add_hrect(y0=REFERENCE[0], y1=REFERENCE[1], opacity=0.2, row=1, col=2, annotation_text="MushroomRL 0.25-0.29")
    fig.update_xaxes(title_text="velocity", row=1, col=1)
    fig.update_yaxes(title_text="position", row=1, col=1)
    fig.update_xaxes(title_text="seed", row=1, col=2)
    fig.update_layout(title="FQI on CarOnHill, 289-start evaluation (FQI has no learning curve: one fit per seed)")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.write_html(path, include_plotlyjs="directory")
    return path


def main():
    parser = base_parser(__doc__.splitlines()[0], seeds=3)
    parser.add_argument("--n-samples", type=int, default=N_SAMPLES)
    args = parser.parse_args()
    env = BaseCarOnHill(obj_name="car_on_hill", verbosity=0)
    metric = GridStartsDiscountedReward("ernst_289_starts", verbosity=0)
    scores, returns, wall = {}, [], {}
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        start = time.perf_counter()
        pipe = make_pipeline(seed, metric, n_samples=args.n_samples)
        out = pipe.learn(env=env, store=args.store, progress=False)
        scores[seed] = out.policy_eval["eval_mean"]
        returns.append(out.policy_eval["per_episode"])
        wall[seed] = seconds_since(start)
        status = "/".join(r.status for r in pipe.last_run.records)
        print(f"seed {seed}: {scores[seed]:.4f} ({wall[seed]} s, stages {status})", flush=True)
    summary = summarise([scores[s] for s in sorted(scores)])
    gap = print_comparison("FQI CarOnHill (289 starts)", summary, REFERENCE, REFERENCE_TEXT)
    html = write_grid_html(os.path.join(OUT_DIR, "fqi_car_on_hill_grid.html"), metric, returns, scores)
    path = write_result("fqi_car_on_hill", {"row": "FQI on BaseCarOnHill, 289-start metric", "summary": summary,
                                            "reference": REFERENCE, "reference_text": REFERENCE_TEXT,
                                            "difference_se": gap, "n_samples": args.n_samples, "seconds": wall,
                                            "command": command_line(), "html": html})
    print(f"wrote {path} and {html}")


if __name__ == "__main__":
    main()
