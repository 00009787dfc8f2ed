"""hw_bridge: run jaxsoft controllers on the physical rig (NDI Polaris + pneumatic valve board).

Modules:
    ndi       NDI Polaris serial protocol (CRC-16/ARC framing, TX/BX parsers, start-up, client)
    valve     this project's valve-board protocol and client (sequence number, CRC, ACK)
    rig       the fixed-rate tick loop: tracker -> controller -> valves, safety, stop signals, logging
    session   one ``jaxsoft rig`` run as a library call (controller, devices, start-up, summary)
    plant     the rig (real or virtual) as a jaxsoft host plant: ``--plant hw_bridge.plant:RigPlant``
    cli       the ``jaxsoft rig`` subcommand (``HELP``, ``add_arguments``, ``run``)
    virtual   simulated Polaris and valve board behind virtual serial ports or ptys (a subpackage)
    firmware/ the Arduino sketch and its safety logic in plain C (host-tested)

See ``docs/how-to/rig.md``.
"""

from ._calibration import PlaneCalibration as PlaneCalibration
from ._calibration import calibration_from_poses as calibration_from_poses
from ._calibration import run_calibration as run_calibration
from ._clock import RealClock as RealClock
from ._clock import VirtualClock as VirtualClock
from ._crc import crc16_arc as crc16_arc
from ._crc import crc16_hex as crc16_hex
from ._errors import CalibrationError as CalibrationError
from ._errors import HardwareError as HardwareError
from ._errors import LogDirectoryError as LogDirectoryError
from ._errors import NDIProtocolError as NDIProtocolError
from ._errors import NDIReplyError as NDIReplyError
from ._errors import NDIResetError as NDIResetError
from ._errors import NDITimeoutError as NDITimeoutError
from ._errors import RigSafetyStop as RigSafetyStop
from ._errors import ValveProtocolError as ValveProtocolError
from ._errors import ValveTimeoutError as ValveTimeoutError
from ._signals import StopSignals as StopSignals
from .ndi import NDIClient as NDIClient
from .ndi import ToolReport as ToolReport
from .ndi import TrackingFrame as TrackingFrame
from .plant import RigPlant as RigPlant
from .rig import CollectPolicy as CollectPolicy
from .rig import RigConfig as RigConfig
from .rig import RigResult as RigResult
from .rig import RunLog as RunLog
from .rig import TrackingPolicy as TrackingPolicy
from .rig import run_rig as run_rig
from .session import SessionConfig as SessionConfig
from .session import run_session as run_session
from .valve import ValveBoardClient as ValveBoardClient
