"""Every ARLO reference name is importable from the package the ARLO reference puts it in (stages or arlo_dag)."""

import pytest

import arlo_dag
import stages

# the environments, blocks and metrics ARLO scripts import from stages
STAGES_NAMES = """LQG BaseCarOnHill DataGenerationRandomUniformPolicy DataPreparationIdentity FeatureEngineeringIdentity
ModelGenerationMushroomOfflineFQI DiscountedReward SomeSpecificMetric
BaseGridWorld BaseCartPole BaseInvertedPendulum BaseMujoco BaseHalfCheetah BaseAnt BaseHopper BaseHumanoid
BaseSwimmer BaseWalker2d DataGenerationMEPOL DataPreparationImputation DataPreparation1NNImputation
DataPreparationMeanImputation FeatureEngineeringRFS FeatureEngineeringFSCMI FeatureEngineeringNystroemMap
ModelGenerationMushroomOnlineDQN ModelGenerationMushroomOnlinePPO ModelGenerationMushroomOnlineSAC
ModelGenerationMushroomOnlineDDPG ModelGenerationMushroomOnlineGPOMDP ModelGenerationMushroomOfflineDoubleFQI
ModelGenerationMushroomOfflineLSPI TDError TimeSeriesRollingAverageDiscountedReward""".split()

# the units, tuners, loaders and helpers ARLO scripts import from arlo_dag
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
