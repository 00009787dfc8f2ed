"""Real robots' recordings: importing a rig's own layout into jaxsoft datasets (``jaxsoft import``) and the
memory fingerprint of any dataset, real or simulated (``jaxsoft fingerprint``). See docs/real_robots.md."""

from ._alignment import alignment_check as alignment_check
from ._alignment import response_onset as response_onset
from ._fingerprint import arx_errors_pct as arx_errors_pct
from ._fingerprint import cubic_residual_pct as cubic_residual_pct
from ._fingerprint import fingerprint as fingerprint
from ._fingerprint import fir_shares as fir_shares
from ._import import ImportResult as ImportResult
from ._import import import_recording as import_recording
from ._import import read_recording as read_recording
from ._import import write_import as write_import
from ._plane import Plane as Plane
from ._plane import fit_plane as fit_plane
from ._plot import plot_fir_shares as plot_fir_shares
from ._spec import ImportSpec as ImportSpec
from ._spec import load_mapping as load_mapping
