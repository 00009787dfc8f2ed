"""jaxsoft: the hybrid adaptive controller for interchangeable soft robots, as functional JAX.

Public API (everything else is private and may change):
"""

from ._arm import ARM_WORKSPACE_RAD as ARM_WORKSPACE_RAD
from ._arm import ArmParams as ArmParams
from ._arm import ArmState as ArmState
from ._arm import SoftArm as SoftArm
from ._arm import arm_params as arm_params
from ._calibrate import WORKSPACE_MM as WORKSPACE_MM
from ._calibrate import CalibrationSpec as CalibrationSpec
from ._calibrate import calibration_figures as calibration_figures
from ._errors import CheckpointError as CheckpointError
from ._errors import ConfigError as ConfigError
from ._errors import DatasetError as DatasetError
from ._errors import JaxsoftError as JaxsoftError
from ._errors import ParameterError as ParameterError
from ._errors import UnknownRobotError as UnknownRobotError
from ._pneumatic import MAX_PRESSURE_BAR as MAX_PRESSURE_BAR
from ._pneumatic import FourChamberParams as FourChamberParams
from ._pneumatic import FourChamberRobot as FourChamberRobot
from ._pneumatic import PlantState as PlantState
from ._pneumatic import chamber_commands as chamber_commands
from ._robots import ROBOT_NAMES as ROBOT_NAMES
from ._robots import arm_grid as arm_grid
from ._robots import index_params as index_params
from ._robots import named_robot as named_robot
from ._robots import named_robots as named_robots
from ._robots import population_size as population_size
from ._robots import rotate_on_base as rotate_on_base
from ._robots import sample_variants as sample_variants
from ._robots import stack_params as stack_params
from ._rollout import random_smooth_actions as random_smooth_actions
from ._rollout import rollout as rollout

__version__ = "0.1.0"
