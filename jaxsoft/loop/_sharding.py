"""The variant axis over devices: a 1-D mesh, ``shard_map`` of a per-shard function, host gathering.

A sweep's work is embarrassingly parallel along the robot-variant axis, so every device gets an equal,
contiguous block of variants and runs the same vmapped program on it; nothing is communicated. The batch
is padded to a multiple of the device count by repeating its last variant (a valid robot, so no NaN
appears in the padding) and the padding is cut off on the host.

Several hosts (``jax.distributed``): every process builds the same chunk inputs (they are a deterministic
function of the sweep configuration), :func:`to_global` hands each device only its own block
(``jax.make_array_from_callback``), and :func:`to_host` gathers the sharded result on every process
(``multihost_utils.process_allgather``). Only process 0 writes files. Launch one process per host::

    JAXSOFT_COORDINATOR=host0:8476 JAXSOFT_NUM_PROCESSES=2 JAXSOFT_PROCESS_ID=<0 or 1> \\
        jaxsoft sweep --distributed ...

(:func:`initialize_distributed` reads these variables; see ``docs/how-to/sweep.md``.)
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = [
    "VARIANT_AXIS",
    "initialize_distributed",
    "is_writer",
    "pad_leading",
    "padded_size",
    "shard_variants",
    "to_global",
    "to_host",
    "variant_mesh",
]

VARIANT_AXIS = "variants"


def variant_mesh(devices=None) -> Mesh:
    """A 1-D mesh named ``"variants"`` over ``devices`` (default: every device of every process)."""
    devices = jax.devices() if devices is None else list(devices)
    if not devices:
        raise ValueError("no devices for the variant mesh")
    return Mesh(np.asarray(devices), (VARIANT_AXIS,))


def padded_size(n: int, multiple: int) -> int:
    """Smallest multiple of ``multiple`` that is at least ``n``."""
    return -(-int(n) // int(multiple)) * int(multiple)


def pad_leading(tree: Any, n: int) -> Any:
    """Pad every leaf's leading axis to length ``n`` by repeating its last row (numpy)."""

    def pad(leaf):
        leaf = np.asarray(leaf)
        m = leaf.shape[0]
        if m > n:
            raise ValueError(f"leading axis {m} longer than the padded size {n}")
        if m == n:
            return leaf
        return np.concatenate([leaf, np.repeat(leaf[-1:], n - m, axis=0)], axis=0)

    return jax.tree_util.tree_map(pad, tree)


def to_global(tree: Any, mesh: Mesh, spec: PartitionSpec) -> Any:
    """Place host (numpy) leaves on ``mesh`` with ``spec``; each device receives only its own block.

    Works unchanged with several processes, provided every process passes the same host values.
    """
    sharding = NamedSharding(mesh, spec)

    def put(leaf):
        leaf = np.asarray(leaf)
        return jax.make_array_from_callback(leaf.shape, sharding, lambda index: leaf[index])

    return jax.tree_util.tree_map(put, tree)


def to_host(tree: Any) -> Any:
    """The full value of (possibly sharded, possibly multi-process) arrays as numpy on this host."""
    if jax.process_count() == 1:
        return jax.tree_util.tree_map(np.asarray, tree)
    from jax.experimental import multihost_utils

    return jax.tree_util.tree_map(
        lambda x: np.asarray(multihost_utils.process_allgather(x, tiled=True)), tree
    )


def shard_variants(fn: Callable, mesh: Mesh, n_sharded: int, n_replicated: int) -> Callable:
    """Jit ``fn`` with its first ``n_sharded`` arguments split along their leading (variant) axis over
    ``mesh`` and the next ``n_replicated`` arguments copied to every device.

    ``fn`` must act row-wise along the variant axis (a ``vmap`` over it): each device then runs ``fn`` on
    its own block, and the outputs (every leaf with the variant axis leading) are concatenated along it.
    The leading size of the sharded arguments must be a multiple of the mesh size (see
    :func:`padded_size`).
    """
    in_specs = (PartitionSpec(VARIANT_AXIS),) * n_sharded + (PartitionSpec(),) * n_replicated
    mapped = jax.shard_map(fn, mesh=mesh, in_specs=in_specs, out_specs=PartitionSpec(VARIANT_AXIS), check_vma=False)
    return jax.jit(mapped)


def initialize_distributed() -> bool:
    """Start ``jax.distributed`` from ``JAXSOFT_COORDINATOR`` (``host:port``), ``JAXSOFT_NUM_PROCESSES``
    and ``JAXSOFT_PROCESS_ID``; without ``JAXSOFT_COORDINATOR`` call ``jax.distributed.initialize()``
    with no arguments (cluster auto-detection: SLURM, Open MPI, Cloud TPU). Returns True once initialised.
    """
    coordinator = os.environ.get("JAXSOFT_COORDINATOR")
    if coordinator:
        jax.distributed.initialize(
            coordinator_address=coordinator,
            num_processes=int(os.environ["JAXSOFT_NUM_PROCESSES"]),
            process_id=int(os.environ["JAXSOFT_PROCESS_ID"]),
        )
    else:
        jax.distributed.initialize()
    return True


def is_writer() -> bool:
    """True on the process that writes results (process 0)."""
    return jax.process_index() == 0

