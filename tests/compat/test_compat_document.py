"""COMPATIBILITY.md names every unit of the reference (none missing)."""

import pathlib

# Every class and module-level function of the ARLO reference.
REFERENCE_UNITS = """Logger AbstractUnit load Block RLPipeline OnlineRLPipeline OfflineRLPipeline AutoRLPipeline
DataGeneration DataGenerationRandomUniformPolicy DataGenerationMEPOL DataPreparation DataPreparationIdentity
DataPreparationImputation DataPreparation1NNImputation DataPreparationMeanImputation FeatureEngineering
FeatureEngineeringIdentity FeatureEngineeringRFS FeatureEngineeringFSCMI FeatureEngineeringNystroemMap ModelGeneration
ModelGenerationMushroomOnline ModelGenerationMushroomOnlineDQN ModelGenerationMushroomOnlineAC
ModelGenerationMushroomOnlinePPO ModelGenerationMushroomOnlineSAC ModelGenerationMushroomOnlineDDPG
ModelGenerationMushroomOnlineGPOMDP ModelGenerationMushroomOffline ModelGenerationMushroomOfflineFQI
ModelGenerationMushroomOfflineDoubleFQI ModelGenerationMushroomOfflineLSPI automatic_model_generation_default
AutoModelGeneration BlockOutput BaseDataSet TabularDataSet BaseEnvironment BaseWrapper BaseObservationWrapper
BaseActionWrapper BaseRewardWrapper BaseGridWorld BaseCarOnHill BaseCartPole BaseInvertedPendulum LQG BaseMujoco
BaseHalfCheetah BaseAnt BaseHopper BaseHumanoid BaseSwimmer BaseWalker2d BasePolicy HyperParameter Numerical Real
Integer Categorical InputLoader LoadSameEnv LoadSameTrainData LoadUniformSubSampleWithReplacement
LoadUniformSubSampleWithReplacementAndEnv LoadDifferentSizeForEachBlock LoadDifferentSizeForEachBlockAndEnv Metric
TDError DiscountedReward TimeSeriesRollingAverageDiscountedReward SomeSpecificMetric Tuner TunerOptuna
TunerGenetic""".split()

# Public methods of the reference that a migrating script calls.
REFERENCE_METHODS = """set_local_prng save update_verbosity pre_learn_check learn get_metric set_metric get_params
set_params consistency_check analyse get_info_MDP full_block_instantiation plot_dict_of_evals update_dict_of_evals
make_policy_deterministic tuples_to_lists arrays_as_data parse_data get_states get_actions get_rewards
get_next_states get_absorbing get_episode_terminals unwrapped sample_from_box_action_space
sample_from_box_observation_space get_optimal_K mutate get_input evaluate which_one_is_better
is_metric_consistent_with_input_loader tune create_explanatory_heatmap_hyperparameters construct_policy""".split()


def _doc():
    return (pathlib.Path(__file__).resolve().parents[2] / 'COMPATIBILITY.md').read_text()


def test_every_reference_unit_is_in_compatibility_md():
    doc = _doc()
    missing = [u for u in REFERENCE_UNITS if f'`{u}' not in doc and f'{u}`' not in doc and f' {u} ' not in doc]
    assert not missing, f'COMPATIBILITY.md does not mention {missing}'


def test_every_reference_method_is_in_compatibility_md():
    doc = _doc()
    missing = [m for m in REFERENCE_METHODS if m not in doc]
    assert not missing, f'COMPATIBILITY.md does not mention {missing}'


def test_the_deliberate_differences_are_stated():
    doc = _doc()
    for phrase in ('env_noise_is_scale', 'uses gamma', 'ignores gamma', 'run directory', 'resume', 'store=',
                   'executor=', 'progress=', 'n_seeds', 'n_holdout_seeds', 'content hash'):
        assert phrase in doc, phrase
