"""The trivial block of bench_scaling_sim.py: its stage sleeps, its metric is a parabola of its ``x``.

A module of its own (imported by reference on the workers, like any block library) so that the script
itself imports no arlo_dag at module level.
"""

import math
import time
from statistics import NormalDist

from arlo_dag import (
    BlockOutput,
    Capabilities,
    Metric,
    ModelGeneration,
    Real,
    stage,
)


def sleep_seconds(params):
    """``seconds``, times a log-normal factor of spread ``spread`` (mean 1) drawn from ``x``'s quantile: a
    trial's duration depends on its configuration, as a real trial's does (0: every trial ``seconds``)."""
    spread = float(params.get("spread", 0.0) or 0.0)
    if not spread:
        return float(params["seconds"])
    x = min(max(float(params["x"]), 1e-3), 1 - 1e-3)
    return float(params["seconds"]) * math.exp(spread * NormalDist().inv_cdf(x) - spread ** 2 / 2)


@stage(version="1")
def sleep_stage(params, data, env, seed):
    """Sleep :func:`sleep_seconds` (no CPU) and pass the inputs through."""
    time.sleep(sleep_seconds(params))
    return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env)


class SleepBlock(ModelGeneration):
    """A block whose stage only sleeps; ``x`` is the tuned hyper-parameter, ``seconds`` the sleep."""

    capabilities = Capabilities()
    stage_function = staticmethod(sleep_stage)

    def default_algo_params(self):
        return {"x": Real(hp_name="x", current_actual_value=0.5, range_of_values=[0.0, 1.0], to_mutate=True,
                          obj_name="x"),
                "seconds": Real(hp_name="seconds", current_actual_value=0.5, range_of_values=[0.0, 60.0],
                                obj_name="seconds"),
                "spread": Real(hp_name="spread", current_actual_value=0.0, range_of_values=[0.0, 3.0],
                               obj_name="spread")}


class Parabola(Metric):
    """``-(x - 0.3)^2`` of the block's ``x``: something for the samplers to climb, at no cost."""

    higher_is_better = True

    def evaluate(self, block_res, block=None, train_data=None, env=None):
        x = float(block.algo_params["x"].current_actual_value)
        self.eval_mean, self.eval_var = -(x - 0.3) ** 2, 0.0
        return self.eval_mean


def sleep_block(seconds, spread=0.0):
    """The block sleeping ``seconds`` per trial (times a log-normal factor of ``spread``: see
    :func:`sleep_seconds`), and its metric."""
    metric = Parabola(obj_name="parabola", verbosity=0)
    block = SleepBlock(eval_metric=metric, obj_name="sleep", verbosity=0)
    params = block.get_params()
    params["seconds"] = params["seconds"].with_value(float(seconds))
    params["spread"] = params["spread"].with_value(float(spread))
    block.set_params(params)
    return block, metric
