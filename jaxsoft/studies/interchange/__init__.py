"""Interchangeability measured over a whole population: for every robot, each shared controller's tracking
error divided by that of a controller trained on that robot's own data (docs/interchange.md).

* every robot of the population gets its own dataset (one vmapped collection per chunk of robots) and its
  own LSTM and GRU (trained together, the model axis vmapped, :func:`jaxsoft.learn._train_population.train_population`),
  kept as one stacked checkpoint per chunk with an index;
* the shared controllers: the paper's hybrid (the source robot's LSTM, w = 0.1), the adaptive hybrid, the
  source's LSTM alone, LSTMs trained on data pooled from ``M`` robots of the mold (the same total samples)
  alone and under the adaptive hybrid, GRU + K, K alone and ARX alone;
* the robot-specific ones: the robot's own LSTM, the hybrid and the adaptive hybrid with it, its own GRU + K;
* every closed loop on every robot, trajectory and trial shares one plant-noise key across controllers.

:func:`run_interchange` runs or resumes the study into a folder; :func:`summarise` gives the ratios and
their distribution per controller (median, 90th and 95th percentile, the share of robots at or below 1.5).
"""

from ._config import PLANT_OF_MODEL as PLANT_OF_MODEL
from ._config import QUICK as QUICK
from ._config import InterchangeConfig as InterchangeConfig
from ._report import interchange_markdown as interchange_markdown
from ._report import plot_distance as plot_distance
from ._report import plot_ratios as plot_ratios
from ._report import rows_csv as rows_csv
from ._report import summarise as summarise
from ._report import write_outputs as write_outputs
from ._study import parameter_distance as parameter_distance
from ._study import run_interchange as run_interchange
