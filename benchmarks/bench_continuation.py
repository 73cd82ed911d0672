"""Budget continuation: a TPE tuning of FQI's ``n_iterations`` alone, with and without continuation.

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_continuation.py [--quick] [--repeats 1] [--problem w3]
        [--point-every auto,1,4]

The problem: W1's pipeline (5,000 random CarOnHill samples -> identity -> identity -> FQI with scikit-learn
extra-trees, ``n_estimators`` fixed at 20, ``random_state`` 0 -> DiscountedReward, 10 episodes, batch), tuned
by TunerOptuna TPE (12 trials, ``n_iterations`` in [5, 40], LoadSameEnv, no hold-out seeds, no heatmap),
serially, on a fresh store and run directory per run.

Each mode runs in its own Python process (both pay the same imports and first key walk): "with" is the
engine's default, "without" sets ``$ARLO_DAG_NO_CONTINUATION=1`` (points neither stored nor read).
Recorded per mode: the tuning's seconds (wall and this process's CPU: on a loaded machine the CPU
seconds are the steadier figure), the FQI iterations fitted (the budget points the stages offered,
:func:`arlo_dag.engine.continuation.points_offered`), the trials' ``n_iterations``, every trial's score,
the best score and the store's size.  The targets: with continuation at most 0.2x the iterations and 0.25x
the seconds, with the same trials and scores.

``--point-every auto,1,4`` runs "with" once per spacing of the stored points: ``auto`` (the default) leaves
``$ARLO_DAG_POINT_EVERY`` unset (the engine stores the points worth their measured write), ``k`` sets it
(every k-th point and each run's last), each interleaved with the others and "without".

``--problem w3`` tunes W3's ranges instead (``n_estimators`` in [10, 50] too, ``n_iterations`` in [5, 20]) on
the same pipeline: trials then share a family only when they draw the same ``n_estimators``.
``--problem dqn`` tunes DQN's ``n_epochs`` alone in [1, 12] on CartPole (8 trials, 300 steps per epoch after a
100-step replay fill, DiscountedReward 5 episodes batch): "iterations" are then epochs.
``--problem cheap`` tunes ``n_iterations`` alone in [1, 100] with cheap fits (5 extra-trees on 500 samples,
DiscountedReward 3 episodes): an iteration costs about as much as a few point writes, so what the points
cost shows; the target there is at most 0.5x the seconds.
``--warm`` plans the pipeline once before the clock starts, so that the tuning's seconds leave out the
first walk of its code (the same in both modes, paid once per process: about 1 s here, which is most of
a cheap tuning's fixed cost).
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

SIZES = {
    "full": dict(n_samples=5000, n_estimators=20, it_range=(5, 40), n_trials=12, n_episodes=10),
    "quick": dict(n_samples=800, n_estimators=5, it_range=(2, 10), n_trials=6, n_episodes=3),
}
# --problem w3: the W3 ranges of bench_workloads.py (n_estimators tuned too) on the same pipeline
W3 = {"full": dict(it_range=(5, 20), ne_range=(10, 50)), "quick": dict(it_range=(2, 6), ne_range=(3, 8))}
# --problem dqn: DQN on CartPole (horizon 100), n_epochs alone tuned, 300 steps per epoch
DQN = {"full": dict(epoch_range=(1, 12), n_steps=300, n_trials=8, n_episodes=5),
       "quick": dict(epoch_range=(1, 4), n_steps=60, n_trials=4, n_episodes=2)}
# --problem cheap: the same tuning with cheap fits (3 small trees on 300 samples): the points' own cost counts
CHEAP = {"full": dict(n_samples=500, n_estimators=5, it_range=(1, 100), n_trials=12, n_episodes=3),
         "quick": dict(n_samples=200, n_estimators=2, it_range=(2, 10), n_trials=6, n_episodes=2)}
TARGETS = {"n_iterations": {"iterations": 0.2, "seconds": 0.25}, "cheap": {"seconds": 0.5}}


def pipeline(cfg):
    """W1's pipeline with only FQI's ``n_iterations`` tunable."""
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter
    from sklearn.ensemble import ExtraTreesRegressor

    from arlo_dag import Categorical, DiscountedReward, Integer, OfflineRLPipeline
    from stages import (
        DataGenerationRandomUniformPolicy,
        DataPreparationIdentity,
        FeatureEngineeringIdentity,
        ModelGenerationMushroomOfflineFQI,
    )

    m = DiscountedReward(obj_name="dr", n_episodes=cfg["n_episodes"], batch=True, verbosity=0)
    low, high = cfg["it_range"]
    params = {
        "policy": Categorical(hp_name="policy", current_actual_value=EpsGreedy(epsilon=Parameter(value=0)),
                              obj_name="policy"),
        "approximator": Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor,
                                    obj_name="approximator"),
        "n_iterations": Integer(hp_name="n_iterations", current_actual_value=low, range_of_values=[low, high],
                                to_mutate=True, obj_name="n_iterations"),
        "n_estimators": Integer(hp_name="n_estimators", current_actual_value=cfg["n_estimators"],
                                range_of_values=list(cfg.get("ne_range") or [2, 1000]),
                                to_mutate="ne_range" in cfg, obj_name="n_estimators"),
        "random_state": Integer(hp_name="random_state", current_actual_value=0, obj_name="random_state"),
    }
    gen = DataGenerationRandomUniformPolicy(
        eval_metric=m, obj_name="gen", verbosity=0,
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=cfg["n_samples"], obj_name="ns")})
    blocks = [gen, DataPreparationIdentity(eval_metric=m, obj_name="prep", verbosity=0),
              FeatureEngineeringIdentity(eval_metric=m, obj_name="fe", verbosity=0),
              ModelGenerationMushroomOfflineFQI(eval_metric=m, obj_name="fqi", algo_params=params, verbosity=0)]
    return OfflineRLPipeline(list_of_block_objects=blocks, eval_metric=m, obj_name="w1", verbosity=0), m


def dqn_block(cfg):
    """DQN on CartPole with only ``n_epochs`` tunable (small replay fill, epsilon 0.1, lr 1e-2)."""
    from mushroom_rl.utils.parameters import Parameter

    from arlo_dag import DiscountedReward, Integer
    from stages import ModelGenerationMushroomOnlineDQN

    m = DiscountedReward(obj_name="dr", n_episodes=cfg["n_episodes"], batch=True, verbosity=0)
    block = ModelGenerationMushroomOnlineDQN(m, "dqn", verbosity=0)
    block.set_param_values(initial_replay_size=100, n_episodes=None, n_episodes_per_fit=None, n_steps=cfg["n_steps"],
                           n_steps_per_fit=1, lr=1e-2, epsilon=Parameter(0.1), target_update_frequency=100)
    params = block.get_params()
    low, high = cfg["epoch_range"]
    params["n_epochs"] = Integer(hp_name="n_epochs", current_actual_value=low, range_of_values=[low, high],
                                 to_mutate=True, obj_name="n_epochs_dqn")
    block.set_params(params)
    return block, m


def one_mode(cfg, tmp):
    """Tune once in this process; the figures as a dict."""
    from arlo_dag import LoadSameEnv, Store, TunerOptuna
    from arlo_dag.engine import continuation
    from stages import BaseCarOnHill, BaseCartPole

    if "epoch_range" in cfg:
        pipe, m = dqn_block(cfg)
        env = BaseCartPole("cartpole", horizon=100, verbosity=0)
    else:
        pipe, m = pipeline(cfg)
        env = BaseCarOnHill(obj_name="car_on_hill", verbosity=0)
    tuner = TunerOptuna(block_to_opt=pipe, eval_metric=m, input_loader=LoadSameEnv("same_env", verbosity=0),
                        obj_name="cont", sampler="TPE", n_trials=cfg["n_trials"], n_holdout_seeds=0,
                        create_heatmap=False, progress=False, verbosity=0, run_dir=os.path.join(tmp, "run"))
    store = Store(os.path.join(tmp, "store"))
    if cfg.get("warm") and hasattr(pipe, "list_of_block_objects"):
        from arlo_dag.engine.run import plan_blocks

        plan_blocks(pipe.list_of_block_objects, env=env, eval_metric=m)  # the first key walk, before the clock
    counted = "/train" if "epoch_range" in cfg else None  # an online block's evaluation node offers points too
    before = continuation.points_offered(counted)
    t, cpu = time.perf_counter(), time.process_time()
    _, best = tuner.tune(env=env, store=store)
    seconds, cpu = time.perf_counter() - t, time.process_time() - cpu
    df = tuner.trials_dataframe()
    cols = [c for c in df.columns if c.startswith("param:") and c.endswith(("n_iterations", "n_estimators", "n_epochs"))
            and df[c].nunique() > 1]
    trials = [tuple(int(row[c]) for c in cols) for _, row in df.iterrows()]
    return {"seconds": seconds, "cpu_seconds": cpu, "iterations": continuation.points_offered(counted) - before,
            "best": float(best), "trials": [t[0] if len(t) == 1 else list(t) for t in trials],
            "scores": [float(v) for v in df["eval_mean"]],
            "params": [c.split(".")[-1] for c in cols], "store_mb": store.size() / 2**20}


def run_mode(mode, quick, problem="n_iterations", every="auto", warm=False):
    """Run one mode in a fresh Python process and return its figures (``every``: the point spacing,
    'auto' for the engine's own choice)."""
    env = dict(os.environ)
    env.pop("ARLO_DAG_NO_CONTINUATION", None)
    env.pop("ARLO_DAG_POINT_EVERY", None)
    if every != "auto":
        env["ARLO_DAG_POINT_EVERY"] = str(every)
    if mode == "without":
        env["ARLO_DAG_NO_CONTINUATION"] = "1"
    cmd = [sys.executable, os.path.abspath(__file__), "--child", "--problem", problem] + (["--quick"] if quick else [])
    cmd += ["--warm"] if warm else []
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a small problem (800 samples, 6 trials in [2, 10])")
    ap.add_argument("--repeats", type=int, default=1, help="runs per mode (interleaved); medians reported")
    ap.add_argument("--problem", choices=("n_iterations", "w3", "dqn", "cheap"), default="n_iterations",
                    help="n_iterations: the budget alone in [5, 40]; w3: W3's ranges, n_estimators [10, 50] tuned "
                         "too; dqn: DQN's n_epochs in [1, 12] on CartPole; cheap: the budget alone with cheap fits "
                         "(3 trees, 300 samples)")
    ap.add_argument("--point-every", default="auto", help="comma-separated spacings of the stored points, one "
                    "'with' run each: 'auto' (default: the engine's choice by measured cost) or k (every k-th)")
    ap.add_argument("--warm", action="store_true", help="walk the pipeline's code once before the clock starts (as "
                    "in a process that has planned a pipeline before: a notebook, a second tuning), so that the "
                    "tuning's seconds leave out the first key walk, the same in both modes")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    spacings = [k if k == "auto" else int(k) for k in args.point_every.split(",")]
    size = "quick" if args.quick else "full"
    cfg = {**SIZES[size], **{"w3": W3, "dqn": DQN, "cheap": CHEAP}.get(args.problem, {}).get(size, {}),
           "warm": args.warm}
    if args.child:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(one_mode(cfg, tmp)))
        return
    modes = ["without"] + [("with" if k == "auto" else f"with k={k}") for k in spacings]
    runs = {mode: [] for mode in modes}
    for r in range(args.repeats):
        for mode, every in zip(modes, ["auto", *spacings]):
            res = run_mode("without" if mode == "without" else "with", args.quick, args.problem, every, args.warm)
            runs[mode].append(res)
            print(f"run {r} {mode:>7}: {res['seconds']:.1f} s ({res['cpu_seconds']:.1f} s CPU), {res['iterations']} iterations fitted, best "
                  f"{res['best']:.4f}, store {res['store_mb']:.1f} MiB, trials {res['params']} {res['trials']}, "
                  f"{len(set(res['scores']))} distinct scores",
                  flush=True)

    def med(mode, key):
        xs = sorted(x[key] for x in runs[mode])
        return xs[len(xs) // 2]

    for mode in modes[1:]:
        ratios = {k: med(mode, k) / med("without", k) for k in ("iterations", "seconds", "cpu_seconds")}
        same = all(a["best"] == b["best"] and a["trials"] == b["trials"] and a["scores"] == b["scores"]
                   for a, b in zip(runs[mode], runs["without"]))
        goals = TARGETS.get(args.problem, {})
        tgt = {k: f" (target <= {goals[k]})" if k in goals else "" for k in ("iterations", "seconds")}
        print(f"{mode} / without: iterations {ratios['iterations']:.3f}x{tgt['iterations']}, seconds "
              f"{ratios['seconds']:.3f}x{tgt['seconds']} (CPU seconds {ratios['cpu_seconds']:.3f}x), medians "
              f"{med('without', 'seconds'):.1f} s -> {med(mode, 'seconds'):.1f} s, CPU {med('without', 'cpu_seconds'):.1f}"
              f" s -> {med(mode, 'cpu_seconds'):.1f} s, store {med(mode, 'store_mb'):.0f} MiB; same trials, scores and "
              f"best score: {same}")


if __name__ == "__main__":
    main()
