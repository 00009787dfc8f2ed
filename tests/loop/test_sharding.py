import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _sweep_helpers import tiny_sweep_dir

from jaxsoft.loop._sharding import pad_leading, padded_size, shard_variants, to_global, to_host, variant_mesh
from jaxsoft.studies.sweep import load_errors

TESTS = Path(__file__).resolve().parents[1]
ROOT = TESTS.parent


def test_padded_size_and_pad_leading_repeat_the_last_row():
    assert [padded_size(n, 4) for n in (1, 4, 5, 8)] == [4, 4, 8, 8]
    tree = {"a": np.arange(6.0).reshape(3, 2), "b": np.array([1, 2, 3])}
    out = pad_leading(tree, 5)
    np.testing.assert_array_equal(out["a"][3:], [[4.0, 5.0], [4.0, 5.0]])
    np.testing.assert_array_equal(out["b"], [1, 2, 3, 3, 3])
    with pytest.raises(ValueError, match="longer than the padded size"):
        pad_leading(tree, 2)


def test_shard_variants_on_one_device_is_the_plain_vmap():
    mesh = variant_mesh(jax.devices()[:1])
    fn = jax.vmap(lambda x, s: jnp.sin(x) * s, in_axes=(0, None))
    sharded = shard_variants(fn, mesh, n_sharded=1, n_replicated=1)
    x = np.linspace(0, 1, 8, dtype=np.float32)
    from jax.sharding import PartitionSpec as P

    got = to_host(sharded(to_global(x, mesh, P("variants")), to_global(np.float32(2.0), mesh, P())))
    np.testing.assert_array_equal(got, np.asarray(fn(x, np.float32(2.0))))


_SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax, numpy as np
    from jax.sharding import PartitionSpec as P
    sys.path.insert(0, {tests!r})
    from _sweep_helpers import tiny_config
    from jaxsoft.loop._sharding import pad_leading, to_global
    from jaxsoft.studies.sweep import build_population, make_engine, run_sweep
    from jaxsoft.cli import main

    assert jax.device_count() == 4, jax.devices()
    cfg = tiny_config()
    # the whole sweep through the command line, on 4 devices
    rc = main(["sweep", "--out", {out!r}, *{args!r}, "--no-plot"])
    # one batch by hand: the output really lies on 4 devices, one block of variants each
    eng = make_engine(cfg)
    pop = build_population(cfg)
    robots = pad_leading(jax.tree_util.tree_map(lambda x: np.asarray(x)[:2], pop.params), eng.batch_variants)
    vidx = pad_leading(np.arange(2, dtype=np.int32), eng.batch_variants)
    out = eng.fn(to_global(robots, eng.mesh, P("variants")), to_global(vidx, eng.mesh, P("variants")),
                 *eng._replicated)
    shards = sorted((s.device.id, s.data.shape[0]) for s in out.addressable_shards)
    print("SHARDING " + json.dumps({{"rc": rc, "batch": eng.batch_variants, "devices": len(out.sharding.device_set),
                                     "shards": shards}}))
    """
)


@pytest.mark.slow
def test_sweep_on_four_host_devices_equals_the_single_device_run(tmp_path_factory, tmp_path):
    single = tiny_sweep_dir(tmp_path_factory)
    from _sweep_helpers import TINY_ARGS

    out = tmp_path / "four"
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    script = _SCRIPT.format(tests=str(TESTS), out=str(out), args=TINY_ARGS)
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("SHARDING ")][-1]
    info = json.loads(line[len("SHARDING "):])
    report = json.loads(next(ln for ln in proc.stdout.splitlines() if ln.startswith("{")))
    assert info["rc"] == 0 and report["devices"] == 4 and report["chunks_computed"] == 3
    assert info["devices"] == 4 and info["batch"] == 4 and info["shards"] == [[0, 1], [1, 1], [2, 1], [3, 1]]
    m1, e1 = load_errors(single)
    m4, e4 = load_errors(out)
    assert m1["config_hash"] == m4["config_hash"]
    # equal up to float32 rounding (per-device batches of 1 vs 2 variants take other matmul kernels)
    np.testing.assert_allclose(e4, e1, rtol=1e-4, atol=1e-4)
    assert (out / "results.csv").exists()
