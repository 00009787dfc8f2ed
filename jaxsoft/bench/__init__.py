"""Benchmarks of jaxsoft's compiled programs (``jaxsoft bench``): closed-loop throughput, the LSTM's
fraction of the machine's matmul rate, and the eager-PyTorch baseline, each timed apart from compilation."""

from ._throughput import closed_loop_throughput as closed_loop_throughput
from ._throughput import matmul_peak_gflops as matmul_peak_gflops
from ._throughput import run_benchmarks as run_benchmarks
