"""Digital twins from recordings: least squares of the four-chamber plant's physical parameters to a dataset
through the diffrax plant (optimistix's Levenberg-Marquardt, multiple shooting), the parameters the data
cannot inform, and baselines on the same held-out split (``jaxsoft identify``). See docs/real_robots.md."""

from ._coords import FIT_COORDS as FIT_COORDS
from ._coords import ObservationMap as ObservationMap
from ._fit import FULL as FULL
from ._fit import QUICK as QUICK
from ._fit import FitConfig as FitConfig
from ._identify import IdentifyResult as IdentifyResult
from ._identify import identify as identify
from ._lstm_forward import ForwardConfig as ForwardConfig
from ._report import OUTPUT_FILES as OUTPUT_FILES
from ._report import write_outputs as write_outputs
