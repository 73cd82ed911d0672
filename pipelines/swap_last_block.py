"""Benchmark a new block by swapping it into a measured pipeline.

Pipeline A is the default CarOnHill pipeline with 20,000 samples and extra-trees FQI; pipeline B is
A with its last block swapped for FQI on the reference's XGBoost regressor.  Run it twice:

    python -m arlo_dag run pipelines/swap_last_block.py

The table of B shows the data generation and identity stages as cache hits: only the swapped
block and its evaluation are computed.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from pipelines.default import build_pipeline  # noqa: E402
from stages import BaseCarOnHill, ModelGenerationMushroomOfflineFQI  # noqa: E402

pipeline_a = build_pipeline(n_samples=20000, name="A_extra_trees_fqi")
metric = pipeline_a.eval_metric
pipeline_b = build_pipeline(
    n_samples=20000, name="B_xgboost_fqi",
    model_block=ModelGenerationMushroomOfflineFQI(eval_metric=metric, obj_name="fqi_xgboost"))

pipelines = {"A_extra_trees_fqi": pipeline_a, "B_xgboost_fqi": pipeline_b}
env = BaseCarOnHill(obj_name="car_on_hill")
train_data = None
