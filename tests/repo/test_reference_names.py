"""Every reference name the open issues list is importable from where the issue says."""

import pytest

import arlo_dag
import stages

# Issue 2 item 5, issue 4 "importable from stages", issue 5 "importable from stages / arlo_dag".
STAGES_NAMES = """LQG BaseCarOnHill DataGenerationRandomUniformPolicy DataPreparationIdentity FeatureEngineeringIdentity
ModelGenerationMushroomOfflineFQI DiscountedReward SomeSpecificMetric
BaseGridWorld BaseCartPole BaseInvertedPendulum BaseMujoco BaseHalfCheetah BaseAnt BaseHopper BaseHumanoid
BaseSwimmer BaseWalker2d DataGenerationMEPOL DataPreparationImputation DataPreparation1NNImputation
DataPreparationMeanImputation FeatureEngineeringRFS FeatureEngineeringFSCMI FeatureEngineeringNystroemMap
ModelGenerationMushroomOnlineDQN ModelGenerationMushroomOnlinePPO ModelGenerationMushroomOnlineSAC
ModelGenerationMushroomOnlineDDPG ModelGenerationMushroomOnlineGPOMDP ModelGenerationMushroomOfflineDoubleFQI
ModelGenerationMushroomOfflineLSPI TDError TimeSeriesRollingAverageDiscountedReward""".split()

# Issue 2 item 3, issue 3 items 1-3 and 6, issue 5 items 3-4.
ARLO_NAMES = """Logger Real Integer Categorical BlockOutput TabularDataSet EnvSpec BaseEnvironment BaseWrapper
BaseObservationWrapper BaseActionWrapper BaseRewardWrapper DataGeneration DataPreparation FeatureEngineering
ModelGeneration Metric OnlineRLPipeline OfflineRLPipeline ArloError LoadSameEnv LoadSameTrainData
LoadUniformSubSampleWithReplacement LoadUniformSubSampleWithReplacementAndEnv LoadDifferentSizeForEachBlock
LoadDifferentSizeForEachBlockAndEnv TunerOptuna TunerGenetic AutoModelGeneration AutoRLPipeline
AutoFeatureEngineering BasePolicy DiscountedReward TDError TimeSeriesRollingAverageDiscountedReward""".split()


@pytest.mark.parametrize("name", STAGES_NAMES)
def test_stages_exports_reference_name(name):
    assert isinstance(getattr(stages, name, None), type), f"stages.{name} is missing"
    assert name in stages.__all__


@pytest.mark.parametrize("name", ARLO_NAMES)
def test_arlo_dag_exports_reference_name(name):
    assert isinstance(getattr(arlo_dag, name, None), type), f"arlo_dag.{name} is missing"


def test_metrics_are_the_same_classes_in_both_packages():
    for name in ("DiscountedReward", "SomeSpecificMetric", "TDError", "TimeSeriesRollingAverageDiscountedReward"):
        assert getattr(stages, name) is getattr(arlo_dag, name)
