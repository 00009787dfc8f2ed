"""jaxsoft: the hybrid adaptive controller for interchangeable soft robots, as functional JAX.

Public API (everything else is private and may change). The code lives in subpackages, one concept per
module: ``plants`` (simulated robots and the plant registry), ``controllers`` (LSTM, kinematics, hybrid, CC,
the host wrapper), ``loop`` (closed loop, metrics, sharding), ``learn`` (datasets, collection, training,
checkpoints), ``studies`` (calibration, reproduce, sweeps, benchmarks) and ``cli``.
"""

from ._errors import CheckpointError as CheckpointError
from ._errors import ConfigError as ConfigError
from ._errors import DatasetError as DatasetError
from ._errors import JaxsoftError as JaxsoftError
from ._errors import ParameterError as ParameterError
from ._errors import PlantError as PlantError
from ._errors import UnknownRobotError as UnknownRobotError
from .cli import CLIError as CLIError
from .controllers import AdaptiveHybridController as AdaptiveHybridController
from .controllers import AdaptiveParams as AdaptiveParams
from .controllers import adaptive_params as adaptive_params
from .controllers import ARXController as ARXController
from .controllers import CCController as CCController
from .controllers import Controller as Controller
from .controllers import HostController as HostController
from .controllers import HybridController as HybridController
from .controllers import HybridParams as HybridParams
from .controllers import JacobianController as JacobianController
from .controllers import KinematicsController as KinematicsController
from .controllers import KinematicsParams as KinematicsParams
from .controllers import LSTMConfig as LSTMConfig
from .controllers import LSTMController as LSTMController
from .controllers import LSTMParams as LSTMParams
from .controllers import hybrid_params as hybrid_params
from .controllers import identify_cc as identify_cc
from .controllers import make_hybrid as make_hybrid
from .controllers._lstm import init_lstm_params as init_lstm_params
from .learn import Dataset as Dataset
from .learn import DatasetWriter as DatasetWriter
from .learn import TrainConfig as TrainConfig
from .learn import collect as collect
from .learn import collect_batch as collect_batch
from .learn import load_checkpoint as load_checkpoint
from .learn import load_dataset as load_dataset
from .learn import save_checkpoint as save_checkpoint
from .learn import save_dataset as save_dataset
from .learn import train_lstm as train_lstm
from .loop import ClosedLoopResult as ClosedLoopResult
from .loop import closed_loop as closed_loop
from .loop import closed_loop_batch as closed_loop_batch
from .loop import step_errors_pct as step_errors_pct
from .loop import summarise as summarise
from .plants import ARM_WORKSPACE_RAD as ARM_WORKSPACE_RAD
from .plants import MAX_PRESSURE_BAR as MAX_PRESSURE_BAR
from .plants import PLANT_MODELS as PLANT_MODELS
from .plants import ROBOT_NAMES as ROBOT_NAMES
from .plants import WORKSPACE_MM as WORKSPACE_MM
from .plants import ArmParams as ArmParams
from .plants import ArmState as ArmState
from .plants import FourChamberParams as FourChamberParams
from .plants import FourChamberRobot as FourChamberRobot
from .plants import PlantEntry as PlantEntry
from .plants import PlantState as PlantState
from .plants import TRAJECTORY_NAMES as TRAJECTORY_NAMES
from .plants import SoftArm as SoftArm
from .plants import ElasticaArm as ElasticaArm
from .plants import arm_grid as arm_grid
from .plants import arm_params as arm_params
from .plants import chamber_commands as chamber_commands
from .plants import index_params as index_params
from .plants import memory_figures as memory_figures
from .plants import named_robot as named_robot
from .plants import named_robots as named_robots
from .plants import plant_entry as plant_entry
from .plants import plant_names as plant_names
from .plants import population_size as population_size
from .plants import random_smooth_actions as random_smooth_actions
from .plants import register_plant as register_plant
from .plants import rollout as rollout
from .plants import rotate_on_base as rotate_on_base
from .plants import scale_memory as scale_memory
from .plants import sample_variants as sample_variants
from .plants import stack_params as stack_params
from .plants import trajectory as trajectory
from .studies._calibrate import CalibrationSpec as CalibrationSpec
from .studies._calibrate import calibration_figures as calibration_figures
from .studies.reproduce import ReproduceConfig as ReproduceConfig
from .studies.reproduce import reproduce as reproduce
from .studies._sim_study import run_sim_study as run_sim_study
from .studies.sweep import SweepConfig as SweepConfig
from .studies.sweep import run_sweep as run_sweep

__version__ = "0.1.0"
from .recordings import ImportSpec as ImportSpec
from .recordings import alignment_check as alignment_check
from .recordings import fingerprint as fingerprint
from .recordings import fir_shares as fir_shares
from .recordings import import_recording as import_recording
from .recordings import plot_fir_shares as plot_fir_shares
from .recordings import write_import as write_import
