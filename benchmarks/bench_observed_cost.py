"""What recording a stage's run-time inputs costs, on real stages: the default pipeline's FQI and a DQN on
CartPole.

    OMP_NUM_THREADS=1 python benchmarks/bench_observed_cost.py [--repeats 3] [--quick]

Each stage function is called as the engine calls it (the same params, data, environment and seed, with
the global generators seeded), alternately without and with a
:class:`~arlo_dag.identity.observed.Recording` around it (the audit hook, the recording ``os.environ``,
and the fingerprints of what was read, computed when the stage ends).  Printed per stage:

- the median seconds of each mode and their ratio (a difference of two noisy timings on a shared
  machine: read it with the next line);
- the audit events the stage raised and the recording's own cost measured directly: the events times
  the hook's cost per event (timed on the same events), plus the time to fingerprint what was read.
  That is the recording's overhead as a share of the stage, the figure the 2 % target is about.

``--quick`` runs a 10,000-sample, 5-iteration FQI and 2,000 DQN steps (a smoke run, not the figure).
"""

import argparse
import os
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from arlo_dag.core.seeding import seeded_global_generators  # noqa: E402
from arlo_dag.engine.node_run import execute_node  # noqa: E402
from arlo_dag.identity import observed  # noqa: E402


class _EventCounter:
    """Counts the audit events raised while ``on`` (a second hook, beside the recorder's)."""

    def __init__(self):
        self.on, self.events = False, []
        sys.addaudithook(self.hook)

    def hook(self, event, args):
        if self.on:
            self.events.append((event, args))


def _stage_inputs(plan, node_name):
    """Run the plan's nodes before ``node_name`` uncached; return that node and what it is called with."""
    results = {}
    for node in plan.nodes:
        if node.name == node_name:
            up = results.get(node.upstream)
            data, env = (up[0].train_data, up[0].env) if up is not None else (plan.source.train_data, plan.source.env)
            return node, data, env
        up = results.get(node.upstream)
        results[node.name] = execute_node(node, up, plan.source, None)
    raise KeyError(node_name)


def _call(node, data, env, recording):
    params = dict(node.params)
    start = time.perf_counter()
    with seeded_global_generators(node.seed):
        if recording is None:
            node.fn(params, data, env, node.seed)
        else:
            with recording:
                node.fn(params, data, env, node.seed)
            recording.inputs()
    return time.perf_counter() - start


def _hook_cost(events):
    """Seconds the recorder's hook spends on ``events`` (replayed with a recording active)."""
    rec = observed.Recording()
    with rec:
        start = time.perf_counter()
        for event, args in events:
            observed._RECORDER.audit(event, args)
        return time.perf_counter() - start


def measure(label, node, data, env, repeats):
    counter = _EventCounter()
    plain, recorded = [], []
    for _ in range(repeats):
        plain.append(_call(node, data, env, None))
        recorded.append(_call(node, data, env, observed.Recording()))
    rec = observed.Recording()
    counter.on = True
    with seeded_global_generators(node.seed), rec:
        node.fn(dict(node.params), data, env, node.seed)
    counter.on = False
    start = time.perf_counter()
    inputs = rec.inputs()
    finish = time.perf_counter() - start
    hook = _hook_cost(counter.events)
    p, r = statistics.median(plain), statistics.median(recorded)
    print(f"{label}:")
    print(f"    without recording {p:8.2f} s, with {r:8.2f} s (medians of {repeats}): ratio {r / p:.3f}")
    print(f"    {len(counter.events)} audit events; hook {hook * 1000:.2f} ms + fingerprints {finish * 1000:.2f} ms "
          f"({len(inputs)} inputs) = {100 * (hook + finish) / p:.3f} % of the stage")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--dqn-steps", type=int, default=5000)
    args = ap.parse_args()

    from arlo_dag import DiscountedReward
    from pipelines.default import build_pipeline, extra_trees_fqi_params
    from stages import BaseCarOnHill, BaseCartPole, ModelGenerationMushroomOfflineFQI, ModelGenerationMushroomOnlineDQN

    env = BaseCarOnHill(obj_name="car_on_hill", verbosity=0)
    if args.quick:
        metric = DiscountedReward(obj_name="discounted_reward", n_episodes=10, batch=True)
        fqi = ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi",
                                                algo_params=extra_trees_fqi_params(n_iterations=5))
        pipeline = build_pipeline(n_samples=10000, model_block=fqi)
    else:
        pipeline = build_pipeline()
    plan = pipeline.plan(env=env)
    node, data, stage_env = _stage_inputs(plan, "3:fqi")
    measure(f"FQI ({len(data.get_rewards())} samples, the default pipeline's stage)", node, data, stage_env,
            args.repeats)

    from arlo_dag.engine.metric import SomeSpecificMetric

    cartpole = BaseCartPole(obj_name="cartpole", horizon=500, verbosity=0)
    dqn = ModelGenerationMushroomOnlineDQN(SomeSpecificMetric("none", verbosity=0), "dqn", verbosity=0)
    steps = 2000 if args.quick else args.dqn_steps
    dqn.set_param_values(initial_replay_size=500, n_episodes=None, n_episodes_per_fit=None, n_steps=steps,
                         n_steps_per_fit=1, n_epochs=1)
    from arlo_dag import OnlineRLPipeline

    online = OnlineRLPipeline(list_of_block_objects=[dqn], eval_metric=SomeSpecificMetric("none", verbosity=0),
                              obj_name="dqn_cartpole", verbosity=0)
    plan = online.plan(env=cartpole)
    train = plan.nodes[0]
    node, data, stage_env = _stage_inputs(plan, train.name)
    measure(f"DQN on CartPole ({steps} steps, training node)", node, data, stage_env, args.repeats)


if __name__ == "__main__":
    main()
