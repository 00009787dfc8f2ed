"""Benchmark harness: timing with compilation apart, peak memory, a matmul peak, FLOP counts.

Every timed region is wrapped in ``jax.block_until_ready``; compilation is done ahead of time
(``jit(f).lower(*args).compile()``) and timed on its own, so run times never include it; a figure is
the median of ``repeats`` runs after one warm-up run. The functions here are shared by
``jaxsoft bench`` and the scripts under ``benchmarks/``.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import resource
import sys
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "Timing",
    "time_compiled",
    "time_host",
    "peak_rss_mb",
    "current_rss_mb",
    "matmul_peak_gflops",
    "lstm_flops_per_step",
    "environment",
]


@dataclasses.dataclass(frozen=True)
class Timing:
    """Result of a timed benchmark.

    Attributes:
        compile_s: wall time to lower and compile (s); 0 for host-side code.
        median_s: median wall time of one run (s), compilation excluded.
        times_s: every repeat's wall time (s).
    """

    compile_s: float
    median_s: float
    times_s: tuple[float, ...]

    def as_dict(self, digits: int = 5) -> dict:
        return {
            "compile_s": round(self.compile_s, 3),
            "median_s": round(self.median_s, digits),
            "repeats": len(self.times_s),
            "min_s": round(min(self.times_s), digits),
            "max_s": round(max(self.times_s), digits),
        }


def time_compiled(fn: Callable, *args: Any, repeats: int = 5, static_argnums=()) -> tuple[Timing, Any]:
    """Compile ``jax.jit(fn)`` for ``args`` ahead of time, then time ``repeats`` runs.

    Returns ``(timing, output of the last run)``. One untimed warm-up run precedes the repeats.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    t0 = time.perf_counter()
    compiled = jax.jit(fn, static_argnums=static_argnums).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    dyn_args = [a for i, a in enumerate(args) if i not in set(static_argnums)]
    out = jax.block_until_ready(compiled(*dyn_args))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*dyn_args))
        times.append(time.perf_counter() - t0)
    return Timing(compile_s, float(np.median(times)), tuple(times)), out


def time_host(fn: Callable[[], Any], repeats: int = 3, warmup: int = 1) -> tuple[Timing, Any]:
    """Time a host-side callable (a Python loop, eager PyTorch); its result is blocked on if it is a JAX
    value. ``compile_s`` is the wall time of the warm-up calls (first-call overheads)."""
    t0 = time.perf_counter()
    out = None
    for _ in range(warmup):
        out = jax.block_until_ready(fn())
    warm_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return Timing(warm_s, float(np.median(times)), tuple(times)), out


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MiB), from ``getrusage``."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    # Linux reports KiB, macOS bytes.
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def current_rss_mb() -> float | None:
    """Current resident set size (MiB), from psutil if installed, else ``/proc/self/statm``."""
    try:
        import psutil

        return psutil.Process().memory_info().rss / 2**20
    except ImportError:
        try:
            with open("/proc/self/statm") as f:
                pages = int(f.read().split()[1])
            return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
        except (OSError, ValueError):
            return None


def matmul_peak_gflops(n: int | None = None, repeats: int = 5, dtype=jnp.float32) -> dict:
    """Achieved GFLOP/s of one large square matmul ``(n, n) @ (n, n)`` on the default device.

    This is the reference "peak" the LSTM's throughput is compared with, measured in the same run on the
    same device and dtype (f32; on a GPU at JAX's default matmul precision, as the LSTM uses).
    ``n`` defaults to 1024 on a CPU and 8192 on an accelerator.
    """
    if n is None:
        n = 1024 if jax.default_backend() == "cpu" else 8192
    ka, kb = jax.random.split(jax.random.PRNGKey(0))
    a = jax.random.normal(ka, (n, n), dtype)
    b = jax.random.normal(kb, (n, n), dtype)
    timing, _ = time_compiled(lambda x, y: x @ y, a, b, repeats=repeats)
    flops = 2.0 * n**3
    return {"n": n, "dtype": jnp.dtype(dtype).name, "gflops": flops / timing.median_s / 1e9, **timing.as_dict()}


def lstm_flops_per_step(layers: int, window: int, hidden: int, obs_dim: int = 2, act_dim: int = 2) -> int:
    """Floating-point operations of one LSTM controller forward (one robot, one control tick).

    Counts the matrix products (2 m n k each) of the stacked LSTM over the ``window`` sequence: per layer
    the input projection ``window x in x 4H`` and the recurrent ``window x H x 4H``, plus the bias add, and
    the linear head ``H x act``. Gate nonlinearities and elementwise updates (about ``10 H`` per element)
    are counted too, as 1 FLOP each.
    """
    features = 2 * obs_dim + act_dim
    total = 0
    for layer in range(layers):
        n_in = features if layer == 0 else hidden
        total += window * (2 * n_in * 4 * hidden + 2 * hidden * 4 * hidden + 4 * hidden)  # matmuls + bias
        total += window * 10 * hidden  # sigmoid x3, tanh x2, 3 products, 2 sums (approximate)
    total += 2 * hidden * act_dim + act_dim
    return int(total)


def environment() -> dict:
    """The device and host the figures were measured on."""
    dev = jax.devices()[0]
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        "device_kind": dev.device_kind,
        "platform": dev.platform,
        "device_count": jax.device_count(),
        "cpu_count": os.cpu_count(),
        "load_average": load,
        "jax": jax.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
