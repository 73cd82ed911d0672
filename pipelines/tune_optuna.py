"""Tune FQI inside an offline CarOnHill pipeline with Optuna's TPE (about a minute on 2 cores).

    python -m arlo_dag run pipelines/tune_optuna.py                     # serial
    python -m arlo_dag run pipelines/tune_optuna.py --workers 2         # a local Dask cluster
    python -m arlo_dag run pipelines/tune_optuna.py --scheduler tcp://HOST:8786

The dataset is generated once (the data generation block is not tuned: every trial after the first
reads it from the store).  The study is a journal file in ``arlo_runs/tune_optuna_car_on_hill/``
(``optuna-dashboard arlo_runs/tune_optuna_car_on_hill/optuna_journal.log``); running the same command
again resumes it, and a finished study is served from the store.
"""

from arlo_dag import LoadSameEnv, TunerOptuna
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline

metric = car_on_hill_metric(n_episodes=10)
env = car_on_hill_env(horizon=100)
pipeline_to_tune = tunable_offline_pipeline(metric, n_samples=3000, n_iterations=(10, 2, 20), n_estimators=(10, 2, 30))
tuner = TunerOptuna(block_to_opt=pipeline_to_tune, eval_metric=metric, input_loader=LoadSameEnv(obj_name="same_env"),
                    obj_name="tune_optuna_car_on_hill", sampler="TPE", n_trials=20, max_time_seconds=600,
                    n_seeds=2, n_holdout_seeds=3, output_save_periodicity=5, verbosity=1)
