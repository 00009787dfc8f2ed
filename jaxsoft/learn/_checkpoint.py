"""LSTM (and GRU) checkpoints: weights + normalisation + configuration in one msgpack file (flax serialization).

File layout (``flax.serialization.msgpack_serialize`` of a dict):

* ``format``: ``"jaxsoft-lstm-checkpoint"``, ``format_version``: 1, ``package_version``;
* ``config``: the :class:`~jaxsoft.controllers._lstm.LSTMConfig` as JSON text, its ``cell`` (``"lstm"`` or
  ``"gru"``) included; a file written before the GRU existed has no ``cell`` and loads as an LSTM;
* ``params``: ``{"variables": <flax variables>, "norm": {"pos_mean", "pos_std", "act_mean", "act_std"}}``
  as raw arrays (msgpack stores the array bytes, so a round trip is bit-exact);
* ``extra``: JSON text with anything else (training summary, dataset metadata).

Loading checks the file's configuration against an expected one (if given) and every stored array
against the shapes that configuration implies; any mismatch or a corrupt file raises
:class:`~jaxsoft._errors.CheckpointError` naming what differs.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization, traverse_util

from ._dataset import package_version
from .._errors import CheckpointError, ConfigError
from .._io import atomic_write_bytes
from ..controllers._lstm import LSTMConfig, LSTMParams, Normalisation, init_lstm_params

__all__ = ["save_checkpoint", "load_checkpoint", "CHECKPOINT_FORMAT", "save_population_checkpoint",
           "load_population_checkpoint", "POPULATION_FORMAT"]

CHECKPOINT_FORMAT = "jaxsoft-lstm-checkpoint"
_VERSION = 1


def _to_numpy_tree(tree):
    return jax.tree_util.tree_map(lambda x: np.asarray(x), tree)


def save_checkpoint(path: str | os.PathLike, config: LSTMConfig, params: LSTMParams, extra: dict | None = None) -> Path:
    """Write ``params`` (weights and normalisation) with ``config`` to ``path`` (atomically).

    Args:
        path: output file (``.msgpack``; parent folders are created).
        config: the network's ``LSTMConfig``, stored with the weights.
        params: the trained ``LSTMParams`` (weights and normalisation).
        extra: a JSON-serialisable dict stored alongside (``jaxsoft train`` keeps its training summary,
            the dataset's metadata and the working space there); ``None`` stores ``{}``.

    Returns:
        The path written.
    """
    return _write(path, _payload(CHECKPOINT_FORMAT, config, params, extra=json.dumps(extra or {})))


def _payload(fmt: str, config: LSTMConfig, params: LSTMParams, **fields) -> dict:
    """The file's dict: format, versions, configuration, weights and normalisation, then ``fields``."""
    return {
        "format": fmt,
        "format_version": _VERSION,
        "package_version": package_version(),
        "config": json.dumps(config.to_dict()),
        "params": {
            "variables": serialization.to_state_dict(_to_numpy_tree(params.variables)),
            "norm": {k: np.asarray(v) for k, v in params.norm._asdict().items()},
        },
        **fields,
    }


def _write(path, payload: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_bytes(path, serialization.msgpack_serialize(payload))


def _shapes(tree) -> dict:
    flat = traverse_util.flatten_dict(tree, sep="/") if isinstance(tree, dict) else {}
    return {k: (tuple(np.shape(v)), str(getattr(v, "dtype", type(v).__name__))) for k, v in flat.items()}


def load_checkpoint(
    path: str | os.PathLike, expected_config: LSTMConfig | None = None
) -> tuple[LSTMConfig, LSTMParams, dict]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Args:
        path: the checkpoint file.
        expected_config: if given, the stored configuration must equal it.

    Returns:
        ``(config, params, extra)``: the stored ``LSTMConfig``, the ``LSTMParams`` (weights and
        normalisation) and the ``extra`` dict given to :func:`save_checkpoint` (``{}`` if none).

    Raises:
        CheckpointError: missing or corrupt file, another format, a configuration other than
            ``expected_config`` (the differing fields are named), or arrays whose shapes do not match
            the stored configuration.

    Examples:
        >>> import jaxsoft
        >>> config, params, extra = jaxsoft.load_checkpoint("runs/lstm/lstm.msgpack")   # jaxsoft train's
        >>> config.label
        '4-10-128-0.1'
        >>> controller = jaxsoft.LSTMController(config)                     # or jaxsoft.make_hybrid(...)
    """
    where = str(path)
    payload = _read(path, "checkpoint")
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{where}: not a jaxsoft LSTM checkpoint (format field missing or wrong)")
    config, extra = _header(payload, where, "checkpoint", ("config", "params", "extra"))
    if expected_config is not None and config != expected_config:
        diffs = [
            f"{f.name}: checkpoint {getattr(config, f.name)!r} vs expected {getattr(expected_config, f.name)!r}"
            for f in dataclasses.fields(LSTMConfig)
            if getattr(config, f.name) != getattr(expected_config, f.name)
        ]
        raise CheckpointError(f"{where}: checkpoint config {config.label} does not match the expected config "
                              f"{expected_config.label} ({'; '.join(diffs)})")
    return config, _params(payload["params"], config, where), extra


def _read(path, kind: str) -> Any:
    """The file's msgpack payload; ``CheckpointError`` naming the file when it cannot be read or parsed."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read {kind} ({exc.strerror or exc})") from exc
    try:
        return serialization.msgpack_restore(raw)
    except Exception as exc:  # msgpack raises several unrelated types on corrupt input
        raise CheckpointError(f"{path}: corrupt {kind}, not a msgpack file ({type(exc).__name__}: {exc})") from exc


def _header(payload: dict, where: str, kind: str, keys: tuple) -> tuple[LSTMConfig, dict]:
    """The format version, the required ``keys``, the configuration and the extra dict, checked."""
    if payload.get("format_version") != _VERSION:
        raise CheckpointError(f"{where}: unsupported {kind} format_version {payload.get('format_version')!r}")
    for key in keys:
        if key not in payload:
            raise CheckpointError(f"{where}: corrupt {kind}, missing '{key}'")
    try:
        return LSTMConfig.from_dict(json.loads(payload["config"])), json.loads(payload["extra"])
    except (json.JSONDecodeError, TypeError, ConfigError) as exc:
        raise CheckpointError(f"{where}: corrupt {kind} config ({exc})") from exc


def _params(stored: Any, config: LSTMConfig, where: str, n: int | None = None) -> LSTMParams:
    """The stored weights and normalisation as ``LSTMParams``, every array's shape checked against ``config``
    (with a leading model axis of ``n`` for a population)."""
    lead = () if n is None else (n,)
    what = f"config {config.label}" if n is None else f"{n} models of config {config.label}"
    if not isinstance(stored, dict) or set(stored) != {"variables", "norm"}:
        raise CheckpointError(f"{where}: corrupt checkpoint, 'params' must hold 'variables' and 'norm'")
    template = jax.eval_shape(lambda: init_lstm_params(config, jax.random.PRNGKey(0)))
    want = {k: (lead + shape, dtype) for k, (shape, dtype) in _shapes(serialization.to_state_dict(template.variables)).items()}
    got = _shapes(stored["variables"])
    if want != got:
        missing = sorted(set(want) - set(got))
        unexpected = sorted(set(got) - set(want))
        wrong = sorted(k for k in set(want) & set(got) if want[k] != got[k])
        details = []
        if missing:
            details.append(f"missing {missing}")
        if unexpected:
            details.append(f"unexpected {unexpected}")
        if wrong:
            details.append("shape/dtype " + ", ".join(f"{k}: {got[k]} vs {want[k]}" for k in wrong[:5]))
        raise CheckpointError(f"{where}: weights do not match {what}: " + "; ".join(details))
    norm_fields = Normalisation._fields
    norm_raw = stored["norm"]
    dims = {"pos_mean": config.obs_dim, "pos_std": config.obs_dim, "act_mean": config.act_dim, "act_std": config.act_dim}
    if not isinstance(norm_raw, dict) or set(norm_raw) != set(norm_fields):
        raise CheckpointError(f"{where}: corrupt checkpoint normalisation; fields must be {list(norm_fields)}")
    for name in norm_fields:
        if np.shape(norm_raw[name]) != lead + (dims[name],):
            raise CheckpointError(f"{where}: normalisation '{name}' has shape {np.shape(norm_raw[name])}, "
                                  f"expected {lead + (dims[name],)} for {what}")
    variables = serialization.from_state_dict(template.variables, stored["variables"])
    variables = jax.tree_util.tree_map(jnp.asarray, variables)
    norm = Normalisation(**{k: jnp.asarray(norm_raw[k]) for k in norm_fields})
    return LSTMParams(variables=variables, norm=norm)


POPULATION_FORMAT = "jaxsoft-network-population"


def save_population_checkpoint(path: str | os.PathLike, config: LSTMConfig, params: LSTMParams,
                               index: list[dict], extra: dict | None = None) -> Path:
    """Write ``N`` networks of one configuration as one stacked file (atomically).

    Layout: as :func:`save_checkpoint`'s, with ``format`` ``"jaxsoft-network-population"``, every array of
    ``params`` carrying a leading model axis ``N``, and ``index``: JSON text of a list of ``N`` dicts, one per
    model in axis order (which robot it belongs to, its seed, its errors, ...).

    Args:
        path: output file (``.msgpack``; parent folders are created).
        config: the networks' configuration.
        params: stacked ``LSTMParams`` (e.g. :class:`~jaxsoft.learn._train_population.PopulationTrainResult`'s).
        index: one JSON-serialisable dict per model.
        extra: anything else, JSON-serialisable.

    Raises:
        ConfigError: ``index`` does not hold one entry per model.
    """
    leaves = jax.tree_util.tree_leaves(params)
    n = {int(np.shape(leaf)[0]) if np.ndim(leaf) else -1 for leaf in leaves}
    if len(n) != 1 or n.pop() != len(index):
        raise ConfigError(f"a population checkpoint needs one index entry per model: {len(index)} entries for "
                          f"leading axes {sorted({np.shape(leaf)[:1] for leaf in leaves})}")
    return _write(path, _payload(POPULATION_FORMAT, config, params, index=json.dumps(list(index)),
                                 extra=json.dumps(extra or {})))


def load_population_checkpoint(path: str | os.PathLike) -> tuple[LSTMConfig, LSTMParams, list[dict], dict]:
    """Read a file written by :func:`save_population_checkpoint`.

    Returns:
        ``(config, params, index, extra)``: the configuration, the stacked ``LSTMParams`` (leading axis
        ``N``), the ``N`` index entries and the extra dict;
        :func:`~jaxsoft.learn._train_population.population_member` takes one model out.

    Raises:
        CheckpointError: missing or corrupt file, another format (a single network's checkpoint is named as
            such), an index whose length differs from the models', or arrays whose shapes do not match the
            configuration.
    """
    where = str(path)
    payload = _read(path, "population checkpoint")
    if isinstance(payload, dict) and payload.get("format") == CHECKPOINT_FORMAT:
        raise CheckpointError(f"{where}: a single network's checkpoint, not a population; load it with "
                              "jaxsoft.load_checkpoint")
    if not isinstance(payload, dict) or payload.get("format") != POPULATION_FORMAT:
        raise CheckpointError(f"{where}: not a jaxsoft population checkpoint (format field missing or wrong)")
    config, extra = _header(payload, where, "population checkpoint", ("config", "params", "index", "extra"))
    try:
        index = json.loads(payload["index"])
    except (json.JSONDecodeError, TypeError) as exc:
        raise CheckpointError(f"{where}: corrupt population checkpoint index ({exc})") from exc
    if not isinstance(index, list):
        raise CheckpointError(f"{where}: the index must be a list, got {type(index).__name__}")
    return config, _params(payload["params"], config, where, n=len(index)), index, extra
