"""A custom offline block around one stage function, and the pipeline that feeds it random CarOnHill data:
what the engine tests build when a stage of their own (a shift, a budget accumulation) is under test."""

from arlo_dag import Capabilities, DataPreparation, DiscountedReward, Integer, OfflineRLPipeline
from stages import DataGenerationRandomUniformPolicy


def n_iterations(n):
    """The budget hyper-parameter of :func:`budget_block`'s blocks."""
    return Integer(hp_name="n_iterations", current_actual_value=n, obj_name="it")


def offline_block(stage_function, budget=False):
    """A DataPreparation class (offline only) running ``stage_function``; with ``budget``, its budget is
    ``n_iterations`` (default 3) and a longer run may continue from a shorter one's points."""

    class Block(DataPreparation):
        capabilities = Capabilities(online=False, offline=True)
        budget_params = ("n_iterations",) if budget else ()

        def default_algo_params(self):
            return {"n_iterations": n_iterations(3)} if budget else {}

    Block.stage_function = staticmethod(stage_function)  # the class body would look the name up globally
    return Block


def after_random_data(make_block, obj_name):
    """A quiet OfflineRLPipeline: 120 random transitions (seeder 2), then ``make_block(metric)``."""
    metric = DiscountedReward(obj_name="dr", n_episodes=1, batch=True, verbosity=0)
    gen = DataGenerationRandomUniformPolicy(
        eval_metric=metric, obj_name="gen", seeder=2, verbosity=0,
        algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=120, obj_name="ns")})
    return OfflineRLPipeline(list_of_block_objects=[gen, make_block(metric)], eval_metric=metric, obj_name=obj_name,
                             verbosity=0)
