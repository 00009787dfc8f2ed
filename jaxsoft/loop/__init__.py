"""The closed loop (controller step, plant step, one ``lax.scan``), its vmapped batches, the run engine (a grid
of runs -> plant-noise keys by one rule -> errors and traces), the tracking-error
metric and the sharding of a population over devices and processes."""

from ._closed_loop import ClosedLoopResult as ClosedLoopResult
from ._closed_loop import closed_loop as closed_loop
from ._closed_loop import closed_loop_batch as closed_loop_batch
from ._metrics import step_errors_pct as step_errors_pct
from ._metrics import summarise as summarise
from ._metrics import tracking_errors_pct as tracking_errors_pct
from ._engine import GridResult as GridResult
from ._engine import run_grid as run_grid
from ._engine import run_key as run_key
from ._engine import run_keys as run_keys
