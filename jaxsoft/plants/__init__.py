"""Simulated plants: the PRB chain, the four-chamber pneumatic robot, the 1-DOF arm, the named robots and
populations, their tracking targets, open-loop rollouts and the plant registry.

Every plant is a static, hashable object with ``init(params) -> state``, ``step(params, state, action, key)
-> (state, observation)`` and ``position(params, state)``; its robot is a parameter pytree (a population is
the same pytree with a leading axis). Registered plants (:func:`plant_entry`) tell a study how to build
them, their populations, targets and working space.
"""

from ._arm import ARM_WORKSPACE_RAD as ARM_WORKSPACE_RAD
from ._arm import ArmParams as ArmParams
from ._arm import ArmState as ArmState
from ._arm import SoftArm as SoftArm
from ._elastica import ElasticaArm as ElasticaArm
from ._arm import arm_params as arm_params
from ._arm import arm_trajectory as arm_trajectory
from ._memory_figures import memory_figures as memory_figures
from ._memory_figures import scale_memory as scale_memory
from ._memory_figures import relaxation_share as relaxation_share
from ._memory_figures import scale_line as scale_line
from ._memory_figures import scale_relaxation as scale_relaxation
from ._pneumatic import MAX_PRESSURE_BAR as MAX_PRESSURE_BAR
from ._pneumatic import MODELS as PLANT_MODELS
from ._pneumatic import FourChamberParams as FourChamberParams
from ._pneumatic import FourChamberRobot as FourChamberRobot
from ._pneumatic import ChamberLayout as ChamberLayout
from ._pneumatic import PAPER_LAYOUT as PAPER_LAYOUT
from ._pneumatic import PneumaticRobot as PneumaticRobot
from ._pneumatic import PlantState as PlantState
from ._pneumatic import chamber_commands as chamber_commands
from ._registry import PlantEntry as PlantEntry
from ._registry import Population as Population
from ._registry import PopulationSpec as PopulationSpec
from ._registry import plant_entry as plant_entry
from ._registry import plant_names as plant_names
from ._registry import register_plant as register_plant
from ._robot_file import RobotFile as RobotFile
from ._robot_file import load_robot as load_robot
from ._robot_file import resolve_robot as resolve_robot
from ._robot_file import save_robot as save_robot
from ._robots import ROBOT_NAMES as ROBOT_NAMES
from ._robots import WORKSPACE_HALF_SIDE_MM as WORKSPACE_HALF_SIDE_MM
from ._robots import WORKSPACE_MM as WORKSPACE_MM
from ._robots import arm_grid as arm_grid
from ._robots import index_params as index_params
from ._robots import named_robot as named_robot
from ._robots import nominal_robot as nominal_robot
from ._robots import named_robots as named_robots
from ._robots import population_size as population_size
from ._robots import rotate_on_base as rotate_on_base
from ._robots import sample_variants as sample_variants
from ._robots import stack_params as stack_params
from ._rollout import random_smooth_actions as random_smooth_actions
from ._rollout import rollout as rollout
from ._trajectories import TRAJECTORY_NAMES as TRAJECTORY_NAMES
from ._trajectories import trajectory as trajectory
from . import _catalogue  # noqa: F401  (registers the built-in plants)
