"""Tune a FQI block on a fixed CarOnHill dataset with the DEAP genetic tuner (about a minute on 2 cores).

    python -m arlo_dag run pipelines/tune_genetic.py [--workers 2 | --scheduler tcp://HOST:8786]

The dataset (4000 random transitions) is made once, through the store; each trial learns on a
sub-sample of 3000 of them with replacement (``LoadUniformSubSampleWithReplacementAndEnv``: the
same sub-sample for every trial that uses the same seed) and is evaluated on the environment.
"""

from arlo_dag import Integer, LoadUniformSubSampleWithReplacementAndEnv, SerialExecutor, TunerGenetic
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_fqi
from stages import DataGenerationRandomUniformPolicy

metric = car_on_hill_metric(n_episodes=10)
env = car_on_hill_env(horizon=100)
_generation = DataGenerationRandomUniformPolicy(
    eval_metric=metric, obj_name="random_data",
    algo_params={"n_samples": Integer(hp_name="n_samples", current_actual_value=4000, obj_name="n_samples")})
train_data = _generation.learn(env=env, executor=SerialExecutor(progress=False)).train_data

tuner = TunerGenetic(block_to_opt=tunable_fqi(metric, n_iterations=(10, 2, 20), n_estimators=(10, 2, 30)),
                     eval_metric=metric,
                     input_loader=LoadUniformSubSampleWithReplacementAndEnv(obj_name="subsample",
                                                                            single_split_length=3000),
                     obj_name="tune_genetic_car_on_hill", n_agents=6, n_generations=4, prob_point_mutation=0.5,
                     tuning_mode="best_performant_elitism", n_seeds=1, n_holdout_seeds=3, output_save_periodicity=5,
                     verbosity=1)
