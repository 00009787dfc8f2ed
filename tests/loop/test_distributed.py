"""A real multi-process run: two local processes joined by ``jax.distributed`` (coordinator on localhost,
Gloo CPU collectives) split the tiny sweep's variant axis between them; process 0 writes the results, and
they equal the single-process run's (the sweep's own tolerance for a different device count)."""

import os
import socket
import subprocess
import sys

import numpy as np
import pytest
from _sweep_helpers import TINY_ARGS, tiny_sweep_dir

from jaxsoft.studies.sweep import load_errors


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_equal_the_single_process_sweep(tmp_path, tmp_path_factory):
    single = tiny_sweep_dir(tmp_path_factory)
    port = _free_port()
    procs, logs = [], []
    for rank in range(2):
        env = dict(os.environ, JAXSOFT_COORDINATOR=f"127.0.0.1:{port}", JAXSOFT_NUM_PROCESSES="2",
                   JAXSOFT_PROCESS_ID=str(rank), XLA_FLAGS="", JAX_PLATFORMS="cpu")
        log = open(tmp_path / f"rank{rank}.log", "w")
        logs.append(log)
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "jaxsoft", "sweep", "--distributed", "--out", str(tmp_path / f"out{rank}"),
             *TINY_ARGS, "--no-plot"], env=env, stdout=log, stderr=subprocess.STDOUT))
    try:
        rcs = [p.wait(timeout=540) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        for log in logs:
            log.close()
    text = "\n".join((tmp_path / f"rank{r}.log").read_text()[-2000:] for r in range(2))
    assert rcs == [0, 0], text
    assert '"devices": 2' in (tmp_path / "rank0.log").read_text(), text  # one device per process, two in all
    assert not (tmp_path / "out1").exists()  # only process 0 writes
    _, ref = load_errors(single)
    _, got = load_errors(tmp_path / "out0")
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-5)
