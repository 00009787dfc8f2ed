"""Controllers: each a pair of pure functions, ``init(params, first_observation) -> state`` and
``step(params, state, observation, target) -> (state, action)``, as an optax transformation is.

The offline LSTM (Eq. 2), the online kinematics controller (Eq. 3-4), the hybrid blend (Eq. 5) and its
factory, the constant-curvature model-based baseline, and :class:`HostController`, which runs any of them
compiled once from plain numpy (the rig, a PyElastica rod, a user's simulator).
"""

from ._adaptive import AdaptiveHybridController as AdaptiveHybridController
from ._adaptive import AdaptiveParams as AdaptiveParams
from ._adaptive import adaptive_params as adaptive_params
from ._arx import ARXController as ARXController
from ._cc import CCController as CCController
from ._cc import identify_cc as identify_cc
from ._factory import make_hybrid as make_hybrid
from ._hybrid import NEVER as NEVER
from ._hybrid import HybridController as HybridController
from ._hybrid import HybridParams as HybridParams
from ._hybrid import hybrid_params as hybrid_params
from ._interface import Controller as Controller
from ._interface import HostController as HostController
from ._jacobian import JacobianController as JacobianController
from ._kinematics import KinematicsController as KinematicsController
from ._kinematics import KinematicsParams as KinematicsParams
from ._lstm import LSTMConfig as LSTMConfig
from ._lstm import LSTMController as LSTMController
from ._lstm import LSTMParams as LSTMParams
from ._registry import BuildSpec as BuildSpec
from ._registry import ControllerEntry as ControllerEntry
from ._registry import build_controller as build_controller
from ._registry import controller_entry as controller_entry
from ._registry import controller_names as controller_names
from ._registry import parse_w as parse_w
from ._registry import register_controller as register_controller
