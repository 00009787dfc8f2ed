import json
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsoft.bench._throughput import (
    closed_loop_setup,
    lstm_flops_per_step,
    matmul_peak_gflops,
    peak_rss_mb,
    time_compiled,
    time_host,
)
from jaxsoft.bench._torch import torch_available
from jaxsoft.controllers._lstm import LSTMConfig, init_lstm_params, lstm_action
from jaxsoft.cli import main


def test_time_compiled_keeps_compilation_apart_and_returns_the_output():
    traces = []

    def f(x):
        traces.append(1)
        return jnp.cumsum(x) * 2.0

    x = jnp.arange(5.0)
    timing, out = time_compiled(f, x, repeats=4)
    np.testing.assert_allclose(out, np.cumsum(np.arange(5.0)) * 2)
    assert len(traces) == 1  # traced once: the timed runs call the compiled executable
    assert len(timing.times_s) == 4 and timing.compile_s > 0 and timing.median_s == np.median(timing.times_s)
    with pytest.raises(ValueError, match="repeats"):
        time_compiled(f, x, repeats=0)


def test_time_host_median_and_warmup():
    calls = []

    def f():
        calls.append(1)
        time.sleep(0.01)
        return 3

    timing, out = time_host(f, repeats=3, warmup=2)
    assert out == 3 and len(calls) == 5 and timing.median_s >= 0.009 and timing.compile_s >= 0.018


@pytest.mark.parametrize("layers, hidden", [(2, 64), (4, 128)])
def test_lstm_flop_count_matches_xla_cost_analysis(layers, hidden):
    """With a window of 1 the scans run once, so XLA's static count covers every operation."""
    cfg = LSTMConfig(layers=layers, window=1, hidden=hidden)
    p = init_lstm_params(cfg, jax.random.PRNGKey(0))
    x, a = jnp.zeros((2, 2)), jnp.zeros((1, 2))
    cost = jax.jit(lambda p, x, a: lstm_action(cfg, p, x, a)).lower(p, x, a).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    assert lstm_flops_per_step(layers, 1, hidden) == pytest.approx(cost["flops"], rel=0.02)
    # the window multiplies the per-layer work
    per_layer = lstm_flops_per_step(layers, 10, hidden) - lstm_flops_per_step(layers, 0, hidden)
    assert per_layer == 10 * (lstm_flops_per_step(layers, 1, hidden) - lstm_flops_per_step(layers, 0, hidden))


def test_matmul_peak_counts_2n3_flops_over_the_best_repeat():
    n = 256
    peak = matmul_peak_gflops(n, repeats=3)
    assert peak["n"] == n and peak["dtype"] == "float32" and peak["repeats"] == 3
    # times are reported rounded to 10 us: 2 % covers the rounding of a ~1 ms product
    assert peak["gflops"] == pytest.approx(2 * n**3 / peak["min_s"] / 1e9, rel=0.02)
    assert peak["gflops_median"] == pytest.approx(2 * n**3 / peak["median_s"] / 1e9, rel=0.02)
    assert peak["gflops"] >= peak["gflops_median"]


def test_peak_rss_is_at_least_the_current_resident_set():
    with open("/proc/self/status") as f:
        vm_rss_kb = next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))
    assert peak_rss_mb() >= 0.99 * vm_rss_kb / 1024


requires_torch = pytest.mark.skipif(not torch_available()[0], reason="the torch baseline needs the bench extra")


@pytest.mark.slow
@requires_torch
def test_torch_eager_hybrid_computes_what_the_jax_hybrid_does():
    """The baseline is only fair if it does the same work: same LSTM output and the same K / action by
    Adam, tick by tick, as jaxsoft's hybrid on the same observations."""
    from jaxsoft.bench._torch import TorchEagerHybrid
    from jaxsoft.controllers._interface import HostController

    setup = closed_loop_setup("2-3-16", w=0.3)
    ctrl = TorchEagerHybrid(setup.lstm_config, w=0.3, threads=1)
    ctrl.load_jax_params(setup.ctrl_params.offline)
    rng = np.random.default_rng(0)
    pos = rng.normal(0, 10, (4, 2))
    act = rng.uniform(-1, 1, (3, 2))
    jax_a = np.asarray(lstm_action(setup.lstm_config, setup.ctrl_params.offline, jnp.asarray(pos, jnp.float32),
                                   jnp.asarray(act, jnp.float32)))
    np.testing.assert_allclose(ctrl.lstm_action(pos, act), jax_a, rtol=1e-4, atol=1e-5)

    host = HostController(setup.controller, setup.ctrl_params)
    obs = rng.normal(0, 8, (8, 2)).astype(np.float32)
    tgt = rng.normal(0, 8, (8, 2)).astype(np.float32)
    ctrl.reset(obs[0])
    host.reset(obs[0])
    for t in range(8):
        a_torch = ctrl.step(obs[t], tgt[t])
        a_jax = host(obs[t], tgt[t])
        np.testing.assert_allclose(a_torch, a_jax, rtol=1e-4, atol=2e-5, err_msg=f"tick {t}")
    np.testing.assert_allclose(ctrl.K.numpy(), np.asarray(host.state.online.K), rtol=1e-4, atol=2e-5)


@pytest.mark.slow
def test_bench_cli_prints_one_json_object_with_the_contract_keys(capsys, tmp_path):
    """One bench run (a whole bench compiles a dozen closed loops: one run serves every check): the JSON
    contract, its figures' consistency, and ``--cpu-devices 2``: the closed loop also timed with its robots
    split over two host devices in a child process, the headline speedups from the faster configuration."""
    out = tmp_path / "bench.json"
    rc = main(["bench", "--json", "--batches", "2,4", "--ticks", "2", "--lstm", "1-3-8", "--cpu-devices", "2",
               "--out", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert len(printed) == 1
    result = json.loads(printed[0])
    assert result == json.loads(out.read_text())
    for key in ("robot_steps_per_s", "lstm_gflops", "matmul_peak_gflops", "speedup_vs_python_loop",
                "speedup_vs_torch_eager", "peak_rss_mb", "device_kind", "compile_s"):
        assert key in result, key
    assert set(result["robot_steps_per_s"]) == {"2", "4"} and all(v > 0 for v in result["robot_steps_per_s"].values())
    assert result["speedup_vs_python_loop"] > 0 and result["matmul_peak_gflops"] > 0
    # the schema's figures are consistent with the FLOP count and with each other
    flops = lstm_flops_per_step(1, 3, 8)
    assert result["lstm_flops_per_robot_step"] == flops
    assert set(result["lstm_gflops"]) == {"4"}  # the LSTM alone is timed at batches >= 64, else the largest
    for b, gflops in result["lstm_gflops"].items():
        # the fraction is the median of the per-round ratios of the interleaved measurement
        rounds = result["lstm_vs_matmul_rounds"][b]
        ratios = np.asarray(rounds["lstm_gflops"]) / np.asarray(rounds["matmul_gflops"])
        assert result["lstm_fraction_of_matmul_peak"][b] == pytest.approx(float(np.median(ratios)), abs=5e-3)
        assert gflops == pytest.approx(float(np.median(rounds["lstm_gflops"])), rel=0.01, abs=0.01)
    assert isinstance(result["device_kind"], str)
    assert result["matmul_peak_gflops"] == max(result["matmul_peak"]["gflops_start"],
                                               result["matmul_peak"]["gflops_end"])
    for b in ("2", "4"):
        assert result["closed_loop_lstm_gflops"][b] == pytest.approx(
            result["robot_steps_per_s"][b] * flops / 1e9, abs=0.01)
        assert result["compile_s"][b] >= 0
        parts = result["breakdown_s"][b]
        assert set(parts) == {"lstm", "kinematics", "plant", "glue", "tick"} and all(
            parts[k] > 0 for k in ("lstm", "kinematics", "plant", "tick"))
        # each part is reported to 4 significant digits: the sum holds to that rounding
        assert parts["glue"] == pytest.approx(parts["tick"] - parts["lstm"] - parts["kinematics"] - parts["plant"],
                                              abs=1e-3 * parts["tick"])
    # the robots split over two host devices, in a child process; this process kept its one device
    assert result["devices"] == 2 and set(result["robot_steps_per_s_all_devices"]) == {"2", "4"}
    best_one = max(result["robot_steps_per_s"].values())
    best_all = max(result["robot_steps_per_s_all_devices"].values())
    best = max(best_one, best_all)
    assert result["speedup_devices"] == (2 if best_all > best_one else 1)
    assert result["speedup_vs_python_loop"] == pytest.approx(  # reported to one decimal, from rounded rates
        best / result["python_loop"]["robot_steps_per_s"], rel=0.01, abs=0.051)
    assert jax.local_device_count() == 1
    if torch_available()[0]:
        assert result["torch_eager"]["available"] and result["speedup_vs_torch_eager"] > 0
    else:
        assert result["speedup_vs_torch_eager"] is None and "torch" in result["speedup_vs_torch_eager_reason"]


@pytest.mark.parametrize("args, needle", [(["--batches", "0"], "--batches must be integers >= 1"),
                                          (["--batches", "a"], "comma-separated integers"),
                                          (["--lstm", "4-x-128"], "layers-window-hidden"),
                                          (["--ticks", "0"], "--ticks must be >= 1"),
                                          (["--cpu-devices", "0"], "--cpu-devices must be >= 1")])
def test_bench_cli_user_errors(capsys, args, needle):
    assert main(["bench", *args]) == 2
    assert needle in capsys.readouterr().err
