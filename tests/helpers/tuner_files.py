"""The pipeline files the CLI tests run: a TunerOptuna over the tunable CarOnHill offline pipeline."""

TUNER_FILE = '''
from arlo_dag import LoadSameEnv, TunerOptuna
from pipelines.tune_problems import car_on_hill_env, car_on_hill_metric, tunable_offline_pipeline

metric = car_on_hill_metric({n_episodes})
env = car_on_hill_env()
tuner = TunerOptuna(block_to_opt=tunable_offline_pipeline(metric, n_samples={n_samples}, n_iterations={n_iterations},
                                                          n_estimators={n_estimators}),
                    eval_metric=metric, input_loader=LoadSameEnv("e"), obj_name="{obj_name}", n_trials={n_trials},
                    n_holdout_seeds=0, {quiet}create_heatmap=False)
'''


def tuner_file(obj_name, n_episodes, n_samples, n_iterations, n_estimators, n_trials, quiet=False):
    """The source of a pipeline file whose ``tuner`` tunes FQI's ``n_iterations`` and ``n_estimators`` (each a
    ``(value, low, high)`` tuple) with ``n_trials`` Optuna trials; ``quiet``: verbosity 0 and no progress bar."""
    return TUNER_FILE.format(obj_name=obj_name, n_episodes=n_episodes, n_samples=n_samples, n_iterations=n_iterations,
                             n_estimators=n_estimators, n_trials=n_trials,
                             quiet="verbosity=0, progress=False, " if quiet else "")
