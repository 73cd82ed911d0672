"""The performance workloads W1-W4 on arlo_dag, each beside the same work written on MushroomRL + scikit-learn.

    OMP_NUM_THREADS=1 python benchmarks/bench_workloads.py [--quick] [--only W1,W3] [--repeats 3]

- W1: 5,000 random CarOnHill samples -> identity -> identity -> FQI (scikit-learn extra-trees, 20 trees,
  10 iterations, greedy policy) -> DiscountedReward (10 episodes, batch), learnt in process: the cold
  first learn(), an unchanged second learn() (all hits) and a swap of FQI's n_estimators 20 -> 30.
  Plain: MushroomRL Core + a uniform random policy (5,000 steps, timed), FQI, a lock-step greedy
  evaluation; the swap's baseline is the swapped stage alone (FQI with 30 trees + its evaluation on the
  data in memory).  The plain FQI fits the framework's own samples (and W3's plain trials the tuner's
  own sub-sample), so that both learn the same policies and evaluate episodes of the same lengths: the
  cost of an evaluation depends on how soon the learnt policy reaches the goal.
- W2: TunerGenetic, 4 agents x 3 generations ('no_elitism'), on W1's pipeline with LoadSameEnv; FQI's
  n_estimators in [10, 50] and n_iterations in [5, 20] tuned; serial (1 worker) and on a Dask
  LocalCluster of 1 and 2 worker processes.  Plain: the data generated once, then every trial's FQI
  and evaluation with the parameters the (serial) tuner chose.
- W3: TunerOptuna TPE, 12 trials, on the FQI block alone with LoadUniformSubSampleWithReplacementAndEnv
  (a with-replacement sub-sample of W1's 5,000 samples), same ranges.  Plain: the same sub-sampling
  and the same 12 trial parameters.
- W4: DiscountedReward over 100 episodes of ARLO's LQG with an extra-trees policy (10 trees fitted to the
  optimal gain), batch vs loop; plain: the same rollouts by hand.

Tuners run with n_holdout_seeds=0, no heatmap, no progress bar, a fresh store and run directory per
run.  Figures are in-process seconds, medians of ``--repeats`` runs (plain and framework interleaved);
a first W1 learn in the process (first key walk, first Parquet write) is reported apart, as is the
start of each Dask cluster (workers up, and on each worker the imports, the first key walk and a tiny
W1 learn without a store: what the serial runs already paid in this process).  One BLAS/torch thread.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import benchmarks.workloads_plain as plain  # noqa: E402
from benchmarks.workloads_targets import report  # noqa: E402

SIZES = {
    "full": dict(n_samples=5000, n_estimators=20, n_iterations=10, n_episodes=10, swap_to=30, ne_range=(10, 50),
                 it_range=(5, 20), n_agents=4, n_generations=3, n_trials=12, w4_episodes=100, w4_trees=10),
    "quick": dict(n_samples=800, n_estimators=5, n_iterations=3, n_episodes=3, swap_to=8, ne_range=(3, 8),
                  it_range=(2, 4), n_agents=2, n_generations=2, n_trials=4, w4_episodes=20, w4_trees=5),
}


def timed(fn, *args, **kwargs):
    """``(fn(*args, **kwargs), seconds)``."""
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t


def med(xs):
    return float(np.median(xs))


def car_on_hill():
    from stages import BaseCarOnHill

    return BaseCarOnHill(obj_name="car_on_hill", verbosity=0)


def metric(cfg):
    from arlo_dag import DiscountedReward

    return DiscountedReward(obj_name="dr", n_episodes=cfg["n_episodes"], batch=True, verbosity=0)


def fqi_block(cfg, m, n_estimators=None, tuned=False):
    from mushroom_rl.policy import EpsGreedy
    from mushroom_rl.utils.parameters import Parameter
    from sklearn.ensemble import ExtraTreesRegressor

    from arlo_dag import Categorical, Integer
    from stages import ModelGenerationMushroomOfflineFQI

    ne = cfg["n_estimators"] if n_estimators is None else n_estimators
    params = {
        "policy": Categorical(hp_name="policy", current_actual_value=EpsGreedy(epsilon=Parameter(value=0)),
                              obj_name="policy"),
        "approximator": Categorical(hp_name="approximator", current_actual_value=ExtraTreesRegressor,
                                    obj_name="approximator"),
        "n_iterations": Integer(hp_name="n_iterations", current_actual_value=cfg["n_iterations"],
                                range_of_values=list(cfg["it_range"]), to_mutate=tuned, obj_name="n_iterations"),
        "n_estimators": Integer(hp_name="n_estimators", current_actual_value=ne, range_of_values=list(cfg["ne_range"]),
                                to_mutate=tuned, obj_name="n_estimators"),
        "random_state": Integer(hp_name="random_state", current_actual_value=0, obj_name="random_state"),
    }
    return ModelGenerationMushroomOfflineFQI(eval_metric=m, obj_name="fqi", algo_params=params, verbosity=0)


def gen_block(cfg, m):
    from arlo_dag import Integer
    from stages import DataGenerationRandomUniformPolicy

    return DataGenerationRandomUniformPolicy(
        eval_metric=m, obj_name="gen", verbosity=0,
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=cfg["n_samples"], obj_name="ns")})


def w1_pipeline(cfg, n_estimators=None, tuned=False):
    from arlo_dag import OfflineRLPipeline
    from stages import DataPreparationIdentity, FeatureEngineeringIdentity

    m = metric(cfg)
    blocks = [gen_block(cfg, m), DataPreparationIdentity(eval_metric=m, obj_name="prep", verbosity=0),
              FeatureEngineeringIdentity(eval_metric=m, obj_name="fe", verbosity=0),
              fqi_block(cfg, m, n_estimators, tuned)]
    return OfflineRLPipeline(list_of_block_objects=blocks, eval_metric=m, obj_name="w1", verbosity=0)


# -- W1 ------------------------------------------------------------------------------------------------------------
def plain_w1(cfg, samples):
    """W1 on MushroomRL: generate 5,000 samples (timed, as the work), then FQI on ``samples`` (the framework's
    own samples, so that both learn the same policy and evaluate the same episodes) and the evaluation."""
    mdp, _ = plain.generate(cfg["n_samples"])
    return plain.trial(mdp, samples, cfg["n_estimators"], cfg["n_iterations"], cfg["n_episodes"]), mdp


def generated_samples(pipe):
    """The MushroomRL samples of the data-generation stage of a learnt pipeline."""
    run = pipe.last_run
    return run.outputs[run.records[0].name].train_data.dataset


def w1(cfg, repeats, tmp):
    from arlo_dag import Store

    env = car_on_hill()
    runs = {k: [] for k in ("cold", "warm", "swap", "plain", "plain_swap")}
    first = None
    for r in range(repeats + 1):  # run 0: the first learn in the process, reported apart
        store = Store(os.path.join(tmp, f"w1_store_{r}"))
        cold_pipe = w1_pipeline(cfg)
        _, cold = timed(cold_pipe.learn, env=env, store=store, progress=False)
        warm_pipe = w1_pipeline(cfg)
        _, warm = timed(warm_pipe.learn, env=env, store=store, progress=False)
        assert all(rec.status == "hit" for rec in warm_pipe.last_run.records), warm_pipe.last_run.records
        swap_pipe = w1_pipeline(cfg, n_estimators=cfg["swap_to"])
        _, swap = timed(swap_pipe.learn, env=env, store=store, progress=False)
        samples = generated_samples(cold_pipe)
        (_, mdp), t_plain = timed(plain_w1, cfg, samples)
        _, t_plain_swap = timed(plain.trial, mdp, samples, cfg["swap_to"], cfg["n_iterations"], cfg["n_episodes"])
        if r == 0:
            first = {"cold": cold, "records": cold_pipe.last_run.records}
            continue
        for k, v in (("cold", cold), ("warm", warm), ("swap", swap), ("plain", t_plain), ("plain_swap", t_plain_swap)):
            runs[k].append(v)
        last = {"cold": cold_pipe.last_run.records, "swap": swap_pipe.last_run.records}
    out = {k: med(v) for k, v in runs.items()}
    out.update(first_cold=first["cold"], runs=runs, records=last)
    print(f"W1 first cold learn in the process: {first['cold']:.3f} s")
    for name, recs in (("cold", last["cold"]), ("swap", last["swap"])):
        print(f"W1 {name} (last run): " + ", ".join(f"{rec.label.split('(')[-1].rstrip(')')} {rec.status} "
                                                     f"{rec.seconds:.3f}s" for rec in recs))
    print("W1 medians:", {k: round(v, 4) for k, v in out.items() if isinstance(v, float)})
    return out


# -- W2 / W3: tuners --------------------------------------------------------------------------------------------------
WARM_UP = dict(n_samples=60, n_estimators=2, n_iterations=1, n_episodes=1, ne_range=(2, 3), it_range=(1, 2))


def _warm_worker():
    """What a worker pays once: imports, the first key walk, the first stage runs (a tiny W1, no store)."""
    import arlo_dag  # noqa: F401
    import stages  # noqa: F401

    w1_pipeline(WARM_UP).learn(env=car_on_hill(), store=False, progress=False)
    return os.getpid()


def start_cluster(n):
    """A DaskExecutor of ``n`` workers, ready: workers up, and on each the imports, the first key walk and a
    tiny W1 learn done (what the serial runs already paid in this process): ``(executor, seconds)``."""
    from arlo_dag import DaskExecutor

    t = time.perf_counter()
    ex = DaskExecutor(n_workers=n)
    ex.client.wait_for_workers(n)
    ex.client.run(_warm_worker)
    return ex, time.perf_counter() - t


def run_tuner(make_tuner, tune_kwargs, workers, tmp, tag):
    """Tune once on a fresh store and run directory: ``(tuner, seconds, cluster_start_seconds)``."""
    from arlo_dag import Store

    store = Store(os.path.join(tmp, f"{tag}_store"))
    tuner = make_tuner(os.path.join(tmp, f"{tag}_run"))
    if workers == 0:  # serial
        _, secs = timed(tuner.tune, store=store, **tune_kwargs)
        return tuner, secs, 0.0
    ex, start = start_cluster(workers)
    try:
        _, secs = timed(tuner.tune, store=store, executor=ex, **tune_kwargs)
    finally:
        ex.close()
    return tuner, secs, start


def trial_params(tuner):
    """``[(n_estimators, n_iterations)]`` of every trial (the columns are ``param:[fqi.]<name>``)."""
    df = tuner.trials_dataframe()

    def column(name):
        return next(df[c] for c in df.columns if c.startswith("param:") and c.split(".")[-1].endswith(name))

    return [(int(ne), int(it)) for ne, it in zip(column("n_estimators"), column("n_iterations"))]


def _tuner_runs(name, cfg, repeats, tmp, make_tuner, tune_kwargs, plain_fn, worker_counts):
    runs = {w: [] for w in worker_counts}
    starts = {w: [] for w in worker_counts if w}
    plain_runs, n_trials = [], None
    for r in range(repeats):
        params = first = None
        for w in worker_counts:
            tuner, secs, start = run_tuner(make_tuner, tune_kwargs, w, tmp, f"{name}_{w}_{r}")
            runs[w].append(secs)
            if w:
                starts[w].append(start)
            if params is None:
                params, first = trial_params(tuner), tuner
                n_trials = len(params)
        _, t_plain = timed(plain_fn, params, first)
        plain_runs.append(t_plain)
        print(f"{name} run {r}: " + ", ".join(f"{w or 'serial'}: {runs[w][-1]:.2f}s" for w in worker_counts)
              + f", plain {t_plain:.2f}s; params {params}")
    out = {"n_trials": n_trials, "plain": med(plain_runs), "runs": runs, "plain_runs": plain_runs}
    for w in worker_counts:
        out[w] = med(runs[w])
        out[f"tpm_{w}"] = 60 * n_trials / out[w]
        if w:
            out[f"start_{w}"] = med(starts[w])
    print(f"{name} medians: " + ", ".join(f"{w or 'serial'} {out[w]:.2f}s ({out[f'tpm_{w}']:.1f} trials/min)"
                                          for w in worker_counts) + f", plain {out['plain']:.2f}s; cluster start "
          + ", ".join(f"{w}w {out[f'start_{w}']:.2f}s" for w in worker_counts if w))
    return out


def w2(cfg, repeats, tmp, worker_counts):
    from arlo_dag import LoadSameEnv, TunerGenetic

    env = car_on_hill()
    w1 = w1_pipeline(cfg)
    w1.learn(env=env, store=False, progress=False)
    samples = generated_samples(w1)  # what every trial's data-generation stage gives (it is not tuned)

    def make(run_dir):
        pipe = w1_pipeline(cfg, tuned=True)
        return TunerGenetic(block_to_opt=pipe, eval_metric=pipe.eval_metric, input_loader=LoadSameEnv(obj_name="same"),
                            obj_name="w2", n_agents=cfg["n_agents"], n_generations=cfg["n_generations"],
                            tuning_mode="no_elitism", n_holdout_seeds=0, create_heatmap=False, progress=False,
                            verbosity=0, run_dir=run_dir)

    def plain_fn(params, tuner):
        mdp, _ = plain.generate(cfg["n_samples"])  # the work of the data generation, done once
        for ne, it in params:
            plain.trial(mdp, samples, ne, it, cfg["n_episodes"])

    return _tuner_runs("W2", cfg, repeats, tmp, make, {"env": env}, plain_fn, worker_counts)


def w3(cfg, repeats, tmp, worker_counts):
    from arlo_dag import LoadUniformSubSampleWithReplacementAndEnv, TunerOptuna

    env = car_on_hill()
    data = gen_block(cfg, metric(cfg)).learn(env=env, store=False, progress=False).train_data
    mdp, _ = plain.generate(cfg["n_samples"])

    def make(run_dir):
        m = metric(cfg)
        loader = LoadUniformSubSampleWithReplacementAndEnv(obj_name="subsample", single_split_length=cfg["n_samples"],
                                                           verbosity=0)
        return TunerOptuna(block_to_opt=fqi_block(cfg, m, tuned=True), eval_metric=m, input_loader=loader,
                           obj_name="w3", sampler="TPE", n_trials=cfg["n_trials"], n_holdout_seeds=0,
                           create_heatmap=False, progress=False, verbosity=0, run_dir=run_dir)

    def plain_fn(params, tuner):
        samples = tuner.inputs[0][0].dataset  # the tuner's own sub-sample: the same FQI inputs
        plain.subsample(samples, cfg["n_samples"], seed=1)  # the work of sub-sampling (its result unused)
        for ne, it in params:
            plain.trial(mdp, samples, ne, it, cfg["n_episodes"])

    return _tuner_runs("W3", cfg, repeats, tmp, make, {"train_data": data, "env": env}, plain_fn, worker_counts)


# -- W4 ----------------------------------------------------------------------------------------------------------------
class _Draw:
    """draw_action(state) of an approximator, one state at a time (what loop mode calls)."""

    def __init__(self, approx):
        self.approx = approx

    def draw_action(self, state):
        return np.asarray(self.approx.predict(np.atleast_2d(state))).reshape(-1)


def lqg():
    from stages import LQG

    return LQG(obj_name="lqg_bench", A=np.eye(2), B=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), Q=0.7 * np.eye(2),
               R=0.3 * np.eye(3), max_pos=3.5, max_action=3.5, env_noise=0.1 * np.eye(2),
               controller_noise=np.eye(3), horizon=15, gamma=0.9, verbosity=0)


def w4(cfg, repeats):
    from sklearn.ensemble import ExtraTreesRegressor

    from arlo_dag import BasePolicy, BlockOutput, DiscountedReward

    env = lqg()
    spec = env.to_spec()
    K = env.get_optimal_K()
    x = np.random.default_rng(0).uniform(-3.5, 3.5, size=(2000, 2))
    approx = ExtraTreesRegressor(n_estimators=cfg["w4_trees"], random_state=0).fit(x, x @ K.T)
    out = BlockOutput("w4_out", policy=BasePolicy(policy=_Draw(approx), regressor_type="generic_regressor",
                                                  approximator=approx))
    seeds = list(range(cfg["w4_episodes"]))
    runs = {k: [] for k in ("batch", "loop", "plain_batch", "plain_loop")}
    for _ in range(repeats):
        for batch in (True, False):
            m = DiscountedReward(obj_name="w4", n_episodes=cfg["w4_episodes"], batch=batch, verbosity=0)
            runs["batch" if batch else "loop"].append(timed(m.evaluate, out, env=spec)[1])
        runs["plain_batch"].append(timed(plain.evaluate_batch, approx.predict, plain.seeded_copies(env, seeds),
                                         greedy=False)[1])
        runs["plain_loop"].append(timed(plain.evaluate_loop, approx.predict, plain.seeded_copies(env, seeds),
                                        greedy=False)[1])
    res = {k: med(v) for k, v in runs.items()}
    res["runs"] = runs
    print("W4 medians:", {k: round(v, 4) for k, v in res.items() if isinstance(v, float)},
          f"speed-up {res['loop'] / res['batch']:.1f}x (plain {res['plain_loop'] / res['plain_batch']:.1f}x)")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes and 1 repeat: a smoke run")
    ap.add_argument("--only", default="W1,W2,W3,W4", help="comma-separated workloads, e.g. W1,W3")
    ap.add_argument("--repeats", type=int, default=None, help="runs per figure (default 3, --quick 1)")
    ap.add_argument("--workers", default="0,1,2", help="tuner worker counts: 0 = serial, n = Dask LocalCluster")
    args = ap.parse_args(argv)
    cfg = SIZES["quick" if args.quick else "full"]
    repeats = args.repeats or (1 if args.quick else 3)
    only = {w.strip().upper() for w in args.only.split(",") if w.strip()}
    worker_counts = [int(w) for w in args.workers.split(",")]
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        if "W1" in only:
            results["W1"] = w1(cfg, repeats, tmp)
        if "W2" in only:
            results["W2"] = w2(cfg, repeats, tmp, worker_counts)
        if "W3" in only:
            results["W3"] = w3(cfg, repeats, tmp, worker_counts)
        if "W4" in only:
            results["W4"] = w4(cfg, repeats)
    print()
    print(report(results, quick=args.quick, repeats=repeats))
    return results


if __name__ == "__main__":
    main()
