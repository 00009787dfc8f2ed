"""A jaxsoft command in a child process that compiles with XLA's default optimisation.

The test run compiles for speed of compilation (``tests/conftest.py``: LLVM at level 0), which suits the many
small programs that run for milliseconds. A few tests run one large program for minutes (``identify``'s
Levenberg-Marquardt fit through the plant's forward-mode Jacobian); optimised code runs those about twice as
fast, so they run their command here. The child shares the run's compilation cache and nothing else changes:
the same command, the same inputs, the same checks on its outputs.
"""

from __future__ import annotations

import os
import subprocess
import sys

_TEST_FLAG = "--xla_backend_optimization_level=0"


def run_jaxsoft(args, timeout_s: float = 1500.0) -> subprocess.CompletedProcess:
    """``python -m jaxsoft ARGS`` with the test run's environment less its LLVM level-0 flag; fails the test
    with the child's output when it exits non-zero."""
    env = dict(os.environ)
    flags = " ".join(f for f in env.get("XLA_FLAGS", "").split() if f != _TEST_FLAG)
    if flags:
        env["XLA_FLAGS"] = flags
    else:
        env.pop("XLA_FLAGS", None)
    proc = subprocess.run([sys.executable, "-m", "jaxsoft", *map(str, args)], env=env, capture_output=True,
                          text=True, timeout=timeout_s, check=False)
    assert proc.returncode == 0, f"jaxsoft {' '.join(map(str, args))} exited {proc.returncode}:\n{proc.stderr[-4000:]}"
    return proc
