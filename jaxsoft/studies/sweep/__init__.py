"""Sweeps over ``w`` and robot variants: one vmapped closed loop per batch, a tidy table written chunk by chunk.

A sweep runs every combination of *variant* (a robot of the population) x *w* (the hybrid's weight of the
kinematics action) x *trajectory* x *trial* through :func:`jaxsoft.loop._closed_loop.closed_loop` and keeps,
per run, the mean, standard deviation and maximum of the per-step tracking error (percent of the working
space, as :mod:`jaxsoft.loop._metrics` defines it). The network weights are shared by every run (``in_axes``
``None``), ``w`` is a traced value of :class:`~jaxsoft.controllers._hybrid.HybridParams`, and the variant axis is split
over every local device (:mod:`jaxsoft.loop._sharding`).

Randomness: the plant-noise key of a run is :func:`jaxsoft.loop.run_key` of ``PRNGKey(seed)``, the variant's
*global* index, the trial and the trajectory's index, so a result never depends on the chunking, the batch size or
the number of devices, and every ``w`` of one (variant, trajectory, trial) sees the same noise (common
random numbers: differences between weights are not blurred by noise).

On disk (``out_dir``)::

    manifest.json            the sweep configuration, its hash, the table's columns
    chunks/chunk_00000.csv   the tidy table of chunk 0: one row per variant x w x trajectory x trial
    chunks/chunk_00000.npz   the same errors as arrays (variant, w, trajectory, trial, [mean std max])
    ...
    results.csv              every chunk's rows (written at the end; ``combined=False`` skips it)
    summary.json, summary.png

A chunk is finished once its ``.npz`` exists; both files are written to a temporary name and renamed, so
an interrupted sweep (Ctrl-C, a killed job, a full disk) leaves only whole chunks, and running the same
sweep again resumes after them. A folder written by another configuration is refused, naming the
differing fields.

Modules: ``_config`` (parsing, :class:`SweepConfig`), ``_engine`` (population, controller, the compiled
batch), ``_store`` (chunks, manifest, resume checks), ``_run`` (:func:`run_sweep`), ``_analysis`` (reading a finished sweep
back, summaries, plots).
"""

from ._analysis import analysis_table as analysis_table
from ._analysis import load_errors as load_errors
from ._analysis import levels_table as levels_table
from ._analysis import load_table as load_table
from ._analysis import per_variant_by_w as per_variant_by_w
from ._analysis import plot_summary as plot_summary
from ._analysis import summarise_sweep as summarise_sweep
from ._config import CONTROLLERS as CONTROLLERS
from ._config import DEFAULT_RUNS_PER_CALL as DEFAULT_RUNS_PER_CALL
from ._config import MANIFEST_FORMAT as MANIFEST_FORMAT
from ._config import SOLVERS as SOLVERS
from ._config import STATS as STATS
from ._config import SweepConfig as SweepConfig
from ._config import SweepDiskError as SweepDiskError
from ._config import SweepError as SweepError
from ._config import config_differences as config_differences
from ._config import file_sha256 as file_sha256
from ._config import parse_values as parse_values
from ._config import parse_weights as parse_weights
from ._engine import build_controller as build_controller
from ._engine import build_population as build_population
from ._engine import make_batch_fn as make_batch_fn
from ._engine import make_engine as make_engine
from ._engine import run_keys as run_keys
from ._engine import sweep_errors as sweep_errors
from ._engine import sweep_targets as sweep_targets
from ._engine import _plant as _plant
from ._run import SweepResult as SweepResult
from ._store import chunk_done as chunk_done
from ._store import chunk_paths as chunk_paths
from ._store import read_manifest as read_manifest
from ._run import run_sweep as run_sweep
