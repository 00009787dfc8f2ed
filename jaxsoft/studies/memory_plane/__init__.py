"""Which physics makes the LSTM necessary: a plane of robots over the response-time scale of the pneumatic
line (``jaxsoft.scale_line``) and the share of the body's stiffness that relaxes (``jaxsoft.scale_relaxation``),
docs/memory_sweep.md.

* in every cell the source robot (alpha0, or a twin) gets its memory fingerprint (the calibration protocol)
  and its own LSTM, trained on its own random walk (all cells' LSTMs in one vmapped training,
  :func:`jaxsoft.train_population`);
* the cell's variants (one draw of the mold, scaled with the cell) run the hybrid at every fixed w of the
  grid (w = 0 the LSTM alone, w = 1 K alone) and the adaptive hybrid, with the cell's LSTM;
* the real robots' fingerprints are placed on the plane (the nearest cell, and the cells inside their
  measured ranges).

:func:`run_memory_plane` runs or resumes the study into a folder, cell by cell; :func:`summarise` gives each
cell's figures and the plane's answers.
"""

from ._config import QUICK as QUICK
from ._config import REAL_ROBOTS as REAL_ROBOTS
from ._config import MemoryPlaneConfig as MemoryPlaneConfig
from ._report import plane_markdown as plane_markdown
from ._report import plot_plane as plot_plane
from ._report import summarise as summarise
from ._report import write_outputs as write_outputs
from ._study import cell_robots as cell_robots
from ._study import run_memory_plane as run_memory_plane
