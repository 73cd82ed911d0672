"""The default tuner dictionaries of the ARLO reference, registered with :mod:`arlo_dag.blocks.registry` when
``stages`` is imported (``arlo_dag`` itself never imports this library).

- offline with an env: ``ModelGenerationMushroomOfflineFQI`` / ``DiscountedReward`` (10 episodes, batch) /
  ``TunerGenetic`` / ``LoadUniformSubSampleWithReplacementAndEnv`` (10000 samples);
- offline without env: FQI / ``TDError`` / ``TunerGenetic`` / ``LoadUniformSubSampleWithReplacement``;
- online: ``ModelGenerationMushroomOnlinePPO`` / ``DiscountedReward`` (10 episodes, batch) / ``TunerGenetic`` /
  ``LoadSameEnv``.

The blocks' ranged numeric hyper-parameters (model ids and seeds excluded) are marked ``to_mutate``.
An entry whose block cannot be built is skipped with a log line.
"""

import sys

from arlo_dag.blocks.metrics import DiscountedReward, TDError
from arlo_dag.blocks.registry import register_default_tuners
from arlo_dag.core.errors import ArloError
from arlo_dag.tuners.genetic import TunerGenetic
from arlo_dag.units.hyperparameter import Integer, Real
from arlo_dag.units.input_loaders import (
    LoadSameEnv,
    LoadUniformSubSampleWithReplacement,
    LoadUniformSubSampleWithReplacementAndEnv,
)

_LIBRARY = sys.modules[__package__]  # the block library (``stages``): its classes are looked up when a factory runs

__all__ = ["tunable_default", "default_tuner"]

_NOT_TUNED = ("verbosity", "random_state", "n_jobs", "seed", "n_train_samples")


def tunable_default(block):
    """Mark the ranged numeric hyper-parameters of a default block ``to_mutate`` (model ids, seeds excluded)."""
    params = block.get_params()
    for name, hp in params.items():
        if isinstance(hp, (Real, Integer)) and hp.range_of_values is not None and name not in _NOT_TUNED:
            hp.to_mutate = True
    block.set_params(params)
    return block


def default_tuner(name, block_cls_name, metric_kind, loader_cls, seeder, n_agents, n_generations, logger):
    """``{name: TunerGenetic}`` over a default ``block_cls_name`` block of the library (``{}``, with a log
    line, when that class does not exist or cannot be built)."""
    block_cls = getattr(_LIBRARY, block_cls_name, None)
    if block_cls is None:
        if logger is not None:
            logger.info(f"default tuner '{name}' skipped: {block_cls_name} does not exist.")
        return {}
    try:
        metric = (DiscountedReward(obj_name=f"{name}_metric", n_episodes=10, batch=True, seeder=seeder)
                  if metric_kind == "discounted_reward" else TDError(obj_name=f"{name}_metric", seeder=seeder))
        block = tunable_default(block_cls(eval_metric=metric, obj_name=f"{name}_block", seeder=seeder))
        loader = (loader_cls(obj_name=f"{name}_loader", seeder=seeder) if loader_cls is LoadSameEnv
                  else loader_cls(obj_name=f"{name}_loader", single_split_length=10000, seeder=seeder))
        return {name: TunerGenetic(block_to_opt=block, eval_metric=metric, input_loader=loader, obj_name=name,
                                   seeder=seeder, n_agents=n_agents, n_generations=n_generations, verbosity=1)}
    except ArloError as exc:
        if logger is not None:
            logger.info(f"default tuner '{name}' skipped: {exc}")
        return {}


def _offline_env(seeder, n_agents, n_generations, logger):
    return default_tuner("offline_fqi_env", "ModelGenerationMushroomOfflineFQI", "discounted_reward",
                         LoadUniformSubSampleWithReplacementAndEnv, seeder, n_agents, n_generations, logger)


def _offline_dataset(seeder, n_agents, n_generations, logger):
    return default_tuner("offline_fqi_td", "ModelGenerationMushroomOfflineFQI", "td_error",
                         LoadUniformSubSampleWithReplacement, seeder, n_agents, n_generations, logger)


def _online(seeder, n_agents, n_generations, logger):
    return default_tuner("online_ppo", "ModelGenerationMushroomOnlinePPO", "discounted_reward", LoadSameEnv, seeder,
                         n_agents, n_generations, logger)


register_default_tuners("offline_env", _offline_env)
register_default_tuners("offline_dataset", _offline_dataset)
register_default_tuners("online", _online)
