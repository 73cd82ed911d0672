"""A cheap block whose score depends only on its hyper-parameters, and the metric that reads it:
what the tuner tests tune when the tuning, not the learning, is under test."""

from arlo_dag import BlockOutput, Capabilities, Categorical, Integer, stage
from arlo_dag.blocks.kinds import ModelGeneration
from arlo_dag.engine.metric import Metric


@stage(version="1")
def score_stage(params, data, env, seed):
    """Score ``k`` (+1 when ``c`` is 'b'), in ``extras['score']``."""
    score = float(params["k"]) + (1.0 if params["c"] == "b" else 0.0)
    return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env, extras={"score": score})


class ScoreBlock(ModelGeneration):
    """Tunes ``k`` (Integer in [1, 9], default 2) and ``c`` ('a' or 'b')."""

    capabilities = Capabilities(online=True, offline=True)
    stage_function = staticmethod(score_stage)

    def default_algo_params(self):
        return {"k": Integer(hp_name="k", current_actual_value=2, range_of_values=[1, 9], to_mutate=True, obj_name="k"),
                "c": Categorical(hp_name="c", current_actual_value="a", possible_values=["a", "b"], to_mutate=True,
                                 obj_name="c")}


class ScoreMetric(Metric):
    """Reads the block's ``extras['score']``."""

    def config(self):
        return {}

    def evaluate(self, block_res, block=None, train_data=None, env=None):
        self.eval_mean = block_res.extras["score"]
        return self.eval_mean


def score_tuner(cls, tmp_path, name="t", **kw):
    """A quiet tuner of class ``cls`` over a ScoreBlock, its run directory under ``tmp_path/name``.

    Args:
        cls: the tuner class (TunerOptuna or TunerGenetic).
        tmp_path: the folder that holds the run directory.
        name: the tuner's obj_name and its run directory's name.
        **kw: more tuner arguments; they override the quiet defaults (no progress, verbosity 0, no held-out
            seeds, no heatmap).

    Returns:
        The tuner, not yet run.
    """
    from arlo_dag import LoadSameEnv

    metric = ScoreMetric(obj_name="score")
    kw = {"progress": False, "verbosity": 0, "n_holdout_seeds": 0, "create_heatmap": False, **kw}
    return cls(block_to_opt=ScoreBlock(eval_metric=metric, obj_name="score_block"), eval_metric=metric,
               input_loader=LoadSameEnv("e"), obj_name=name, run_dir=str(tmp_path / name), **kw)
