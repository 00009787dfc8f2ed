"""Test-wide settings. Global JAX configuration belongs here, never in library modules.

Most of the suite's time is compiling (tracing and XLA) small closed loops whose running takes
milliseconds, so the test run compiles for speed of compilation:

* one persistent compilation cache for the whole run, shared by the xdist workers and by the subprocesses
  the tests start (CLI runs, the two-process run, the host-device children): a program another test or
  process compiled already is loaded, not compiled again. JAX keys every entry on the program, its compile
  options and the device, so a hit is the same executable. It lives in a temporary folder of this run and
  is removed at its end.
* LLVM's optimisation level 0 for the generated CPU code (``--xla_backend_optimization_level=0``): XLA's
  own graph passes and the floating-point semantics are unchanged (no fast-math either way); the code runs
  slower, which no test measures. Benchmarks and the library never set it.

Either can be overridden: an ``XLA_FLAGS`` or ``JAX_COMPILATION_CACHE_DIR`` set by the caller is kept.
"""

import os
import shutil
import sys
import tempfile

# the shared test helpers (_synthetic, _host_plants) importable from the test folders that mirror the package
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")

if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    # set by the controller (or the only process) before the workers start, so that they inherit it
    _CACHE = tempfile.mkdtemp(prefix="jaxsoft-test-jax-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _CACHE
else:
    _CACHE = None  # the caller's cache, or the one of this run's controller: not ours to remove

import jax  # after the environment: a JAX that a plugin imported earlier still gets the cache

jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"] or None)
jax.config.update("jax_persistent_cache_min_compile_time_secs",
                  float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))


def pytest_sessionfinish(session, exitstatus):
    if _CACHE is not None:
        shutil.rmtree(_CACHE, ignore_errors=True)
