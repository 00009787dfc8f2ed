"""The paper's simulation study (section V-D) on PyElastica Cosserat rods, driven through the host-plant seam.

The protocol is the PRB study's (:mod:`jaxsoft.studies._sim_study`) with the rod (:class:`jaxsoft.ElasticaArm`)
as the plant, as the paper ran it:

1. **Data**: ``n_data`` control periods (1 Hz) of the study's random smooth actuation on the nominal rod
   (E 10 kPa, nu 0.5, actuation noise +-0.05), driven step by step through ``ElasticaArm.step``.
2. **CC**: ``B, C, K`` identified on those data (:func:`jaxsoft.controllers._cc.identify_cc`, started from the
   nominal arm's first-principles values); the integral gain chosen on the nominal *rod* on the tuning
   trajectory, ``tune_trials`` trials per gain.
3. **Hybrid**: the arm's LSTM trained on those data; kinematics 1x1, positions / 2.4 rad; ``w = 0.1``. The
   adaptive hybrid (:class:`jaxsoft.AdaptiveHybridController`, its frozen hyper-parameters) is run too.
4. **Test**: the 80-step test trajectory, ``n_trials`` trials (independent actuation noise, the same for
   every controller of a trial) on each rod of the 5 x 5 (E, nu) grid. Error per step
   ``|q_{t+1} - qbar_{t+1}| / 2.4 rad``, mean +- std over steps, trials and rods, in %.

Every closed loop is one :class:`jaxsoft.HostController` (compiled once per worker process, warmed up
before the first tick) on one rod. Rods run in parallel worker processes; each finished run is written to
``<out>/elastica_study/runs/`` at once, and a rerun with the same ``--out`` and settings resumes after the
finished runs (the data and the trained LSTM are cached there too).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError
from ..controllers._lstm import LSTMConfig
from ..plants._arm import ARM_WORKSPACE_RAD, arm_params
from .._parallel import parallel_map

__all__ = ["ElasticaStudyConfig", "run_elastica_study", "elastica_available", "STUDY_CONTROLLERS"]

#: Controllers of the test, in report order.
STUDY_CONTROLLERS = ("Hybrid", "CC", "Adaptive")


def elastica_available() -> bool:
    """Whether PyElastica (the ``elastica`` extra) can be imported here."""
    import importlib.util

    return importlib.util.find_spec("elastica") is not None


@dataclasses.dataclass(frozen=True)
class ElasticaStudyConfig:
    """Everything that fixes the rod study (``quick`` changes only sizes, never the protocol).

    Attributes:
        n_data: control periods of random actuation on the nominal rod (1000, the paper).
        data_max_delta, data_action_range: the random smooth actuation (as the PRB study).
        n_steps: targets of the test and tuning trajectories.
        n_trials: trials per rod (3).
        arms: indices into ``arm_grid()`` (all 25).
        n_elements, safety: the rods (30 elements; the time step 0.25 x the stability limit).
        lstm, max_epochs, train_lr: the arm's LSTM and its training (as the PRB study).
        w: the hybrid's weight (0.1, the paper).
        integral_gains: ``I / max_torque`` searched on the nominal rod.
        tune_trials: trials per gain in that search.
        controllers: which of :data:`STUDY_CONTROLLERS` to test.
        workers: rod processes (``None``: the CPU cores).
    """

    n_data: int = 1000
    data_max_delta: float = 0.1
    data_action_range: tuple = (0.0, 0.75)
    n_steps: int = 80
    n_trials: int = 3
    arms: tuple = tuple(range(25))
    n_elements: int = 30
    safety: float = 0.25
    lstm: LSTMConfig = LSTMConfig(layers=2, window=10, hidden=32, dropout=0.1, obs_dim=1, act_dim=1)
    max_epochs: int = 200
    train_lr: float = 1e-3
    w: float = 0.1
    integral_gains: tuple = (0.0, 0.05, 0.1, 0.2, 0.5)
    tune_trials: int = 3
    controllers: tuple = STUDY_CONTROLLERS
    workers: int | None = None

    @classmethod
    def quick(cls, **overrides) -> "ElasticaStudyConfig":
        """A smoke version: 5 rods (the grid's corners and the nominal), 1 trial, 10-element rods, 300 data
        periods, a small LSTM (1e-2, at most 40 epochs), 40 targets, 3 gains, 1 tuning trial."""
        base = dict(n_data=300, n_steps=40, n_trials=1, arms=(0, 4, 12, 20, 24), n_elements=10,
                    lstm=LSTMConfig(layers=1, window=10, hidden=16, dropout=0.0, obs_dim=1, act_dim=1),
                    max_epochs=40, train_lr=1e-2, integral_gains=(0.0, 0.1, 0.3), tune_trials=1)
        base.update(overrides)
        return cls(**base)

    def __post_init__(self):
        for name in ("n_data", "n_steps", "n_trials", "max_epochs", "tune_trials"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ConfigError(f"elastica study field '{name}' must be an integer >= 1, got {v!r}")
        if self.n_data < 100:
            raise ConfigError(f"elastica study field 'n_data' must be >= 100 (train / val / test split), got {self.n_data}")
        if not self.arms or any(not (0 <= int(a) < 25) for a in self.arms):
            raise ConfigError(f"elastica study field 'arms' must list indices in [0, 25), got {self.arms!r}")
        bad = [c for c in self.controllers if c not in STUDY_CONTROLLERS]
        if bad or not self.controllers:
            raise ConfigError(f"elastica study controllers must be among {STUDY_CONTROLLERS}, got {self.controllers!r}")
        if not (0.0 <= self.w <= 1.0):
            raise ConfigError(f"elastica study field 'w' must lie in [0, 1], got {self.w!r}")
        if not self.integral_gains or any(not (np.isfinite(g) and g >= 0) for g in self.integral_gains):
            raise ConfigError(f"integral_gains must be finite and >= 0, got {self.integral_gains!r}")

    def record(self) -> dict:
        d = dataclasses.asdict(self)
        d["lstm"] = self.lstm.to_dict()
        d.pop("workers")
        return json.loads(json.dumps(d))


# --- worker side -------------------------------------------------------------------------------------

_HOSTS: dict[str, Any] = {}


def _build_host(spec: dict):
    """A warmed-up :class:`HostController` for one controller spec (cached per worker process)."""
    key = spec["key"]
    if key in _HOSTS:
        return _HOSTS[key]
    from ..controllers._cc import CCController, CCParams
    from ..controllers._interface import HostController

    if spec["kind"] == "cc":
        controller, params = CCController(), CCParams(*(jnp.asarray(v, jnp.float32) for v in spec["cc"]))
    else:
        from ..controllers._adaptive import AdaptiveHybridController, adaptive_params
        from ..controllers._factory import make_hybrid
        from ..controllers._kinematics import KinematicsController

        cfg = LSTMConfig.from_dict(spec["lstm_config"])
        lstm_params = jax.tree_util.tree_map(jnp.asarray, spec["lstm_params"])
        kin = KinematicsController(obs_dim=1, act_dim=1)
        kin_params = kin.default_params(pos_scale=ARM_WORKSPACE_RAD, pos_offset=[0.0])
        controller, params = make_hybrid(cfg, lstm_params, kinematics=kin, kinematics_params=kin_params, w=spec["w"])
        if spec["kind"] == "adaptive":
            controller = AdaptiveHybridController(controller.offline, controller.online)
            params = adaptive_params(lstm_params, kin_params)
    host = HostController(controller, params)
    host.warmup(np.zeros(1, np.float32), np.zeros(1, np.float32))
    _HOSTS[key] = host
    return host


def rod_closed_loops(e_pa: float, nu: float, seed: int, targets: np.ndarray, specs: list[dict],
                     n_elements: int, safety: float) -> dict:
    """Each controller of ``specs`` on one rod along ``targets (T, 1)``, the same actuation noise (``seed``)
    for each. Returns ``{name: {"tips": [...], "actions": [...]}}`` (rad, action). Runs in a worker."""
    from ..plants._elastica import ElasticaArm
    from ._elastica_check import run_rod_closed_loop

    rod = ElasticaArm(arm_params(e_pa, nu), n_elements=n_elements, safety=safety, seed=seed)
    out = {}
    for spec in specs:
        try:
            tips, actions = run_rod_closed_loop(_build_host(spec), rod.reset, rod.step, np.asarray(targets))
        except FloatingPointError:  # the rod diverged: a run of NaN, left out of the figures as diverged
            tips, actions = np.full((len(targets), 1), np.nan), np.full((len(targets), 1), np.nan)
        out[spec["name"]] = {"tips": tips[:, 0].tolist(), "actions": actions[:, 0].tolist()}
    return out


def nominal_rod_data(seed: int, config: ElasticaStudyConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (T + 1, 1) rad, actions (T, 1))`` of the nominal rod under the study's random actuation
    (the action sequence of :func:`jaxsoft.studies._sim_study.nominal_arm_data` with the same seed)."""
    from ..plants._elastica import ElasticaArm
    from ._sim_study import data_keys, study_actions

    k_act, _ = data_keys(seed)
    actions = np.asarray(study_actions(k_act, config.n_data, config.data_max_delta, config.data_action_range),
                         np.float64)
    rod = ElasticaArm(arm_params(10e3, 0.5), n_elements=config.n_elements, safety=config.safety, seed=seed)
    positions = [rod.reset()]
    for a in actions:
        positions.append(rod.step(a))
    return np.stack(positions), actions


# --- the study ---------------------------------------------------------------------------------------


class _Store:
    """The study's folder: settings, cached data and LSTM, one JSON file per finished run."""

    def __init__(self, out_dir: Path | None, record: dict, seed: int):
        self.dir = None if out_dir is None else Path(out_dir) / "elastica_study"
        if self.dir is None:
            return
        (self.dir / "runs").mkdir(parents=True, exist_ok=True)
        settings = {"seed": seed, "config": record}
        path = self.dir / "settings.json"
        if path.exists():
            try:
                old = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise ConfigError(f"{path}: unreadable settings of an earlier run ({exc}); remove the folder") from exc
            if old != settings:
                raise ConfigError(f"{self.dir} holds a rod study with other settings; use another --out or remove it")
        else:
            from .._io import atomic_write_text

            atomic_write_text(path, json.dumps(settings, indent=1))

    def load(self, name: str):
        if self.dir is None or not (self.dir / "runs" / f"{name}.json").exists():
            return None
        try:
            return json.loads((self.dir / "runs" / f"{name}.json").read_text())
        except (OSError, json.JSONDecodeError):
            return None  # a torn file from an interrupted write is redone

    def save(self, name: str, value) -> None:
        if self.dir is not None:
            from .._io import atomic_write_text

            atomic_write_text(self.dir / "runs" / f"{name}.json", json.dumps(value))


def _runs(store: _Store, names: list[str], tasks: list[dict], cfg, desc: str, progress: bool) -> list[dict]:
    """Run the tasks not finished yet (resuming from the store), writing each result as it comes."""
    results = [store.load(n) for n in names]
    todo = [i for i, r in enumerate(results) if r is None]
    if todo:
        def keep(j, value):
            store.save(names[todo[j]], value)

        done = parallel_map(rod_closed_loops, [tasks[i] for i in todo], workers=cfg.workers, desc=desc,
                            progress=progress, on_result=keep)
        for i, r in zip(todo, done):
            results[i] = r
    return results


def _cached_data(store: _Store, seed: int, cfg: ElasticaStudyConfig):
    path = None if store.dir is None else store.dir / "data.npz"
    if path is not None and path.exists():
        with np.load(path) as z:
            return z["positions"], z["actions"]
    positions, actions = nominal_rod_data(seed, cfg)
    if path is not None:
        from .._io import atomic_write

        atomic_write(path, lambda f: np.savez(f, positions=positions, actions=actions))
    return positions, actions


def _spec_key(payload: dict) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=lambda x: np.asarray(x).tolist()).encode()).hexdigest()[:16]


def run_elastica_study(
    quick: bool = False,
    seed: int = 0,
    out_dir: str | Path | None = None,
    *,
    progress: bool = False,
    config: ElasticaStudyConfig | None = None,
) -> dict:
    """Run the rod study (module docstring); returns its figures (JSON-serialisable).

    Returns:
        ``{controller: {"mean", "std", "diverged_runs"}`` for each tested controller (% of 2.4 rad),
        ``"per_arm"``, ``"paper"``, ``"definition"``, ``"config"`` (protocol, identified CC model, chosen
        ``I``, the tuning errors, LSTM summary, timings) and ``"figure"``.
    Raises:
        ImportError: PyElastica is not installed (with the install command).
        ConfigError: ``out_dir`` holds a study with other settings.
    """
    from ..controllers._cc import cc_model_from_arm, cc_params, identify_cc
    from ..learn._train import TrainConfig, train_lstm
    from ..loop._metrics import ARM_ERROR_DEFINITION, step_errors_pct
    from ..plants._elastica import import_elastica
    from ..plants._robots import arm_grid
    from ._sim_study import PAPER_SIM_STUDY, _plot, _summary, evaluation_trajectory, tuning_trajectory

    import_elastica()
    cfg = config if config is not None else (ElasticaStudyConfig.quick() if quick else ElasticaStudyConfig())
    say = (lambda *a, **k: print(*a, file=sys.stderr, **k)) if progress else (lambda *a, **k: None)
    timing: dict[str, float] = {}
    t_start = time.perf_counter()

    def lap(name, t0):
        timing[name] = round(time.perf_counter() - t0, 1)
        say(f"[elastica_study] {name}: {timing[name]:.1f} s", flush=True)

    store = _Store(None if out_dir is None else Path(out_dir), cfg.record(), seed)
    nominal = arm_params(10e3, 0.5)
    max_torque = float(nominal.max_torque)

    t0 = time.perf_counter()
    positions, actions = _cached_data(store, seed, cfg)
    lap("data", t0)

    t0 = time.perf_counter()
    ident = identify_cc(positions, actions, max_torque=max_torque, period_s=1.0, init=cc_model_from_arm(nominal))
    model = ident.model
    tr = train_lstm(cfg.lstm, positions, actions, TrainConfig(lr=cfg.train_lr, max_epochs=cfg.max_epochs, seed=seed),
                    progress=False)
    lap("identify_and_train", t0)

    lstm_np = jax.tree_util.tree_map(np.asarray, tr.params)
    hybrid_payload = {"lstm_config": cfg.lstm.to_dict(), "lstm_params": lstm_np, "w": cfg.w}
    hkey = _spec_key({"lstm": cfg.lstm.to_dict(), "params": jax.tree_util.tree_leaves(lstm_np), "w": cfg.w})

    def cc_spec(gain):
        p = tuple(float(v) for v in cc_params(model, gain * max_torque, max_torque, 1.0))
        return {"name": "CC", "kind": "cc", "cc": p, "key": _spec_key({"cc": p})}

    def specs(gain):
        table = {"CC": cc_spec(gain),
                 "Hybrid": {"name": "Hybrid", "kind": "hybrid", **hybrid_payload, "key": "hybrid-" + hkey},
                 "Adaptive": {"name": "Adaptive", "kind": "adaptive", **hybrid_payload, "key": "adaptive-" + hkey}}
        return [table[c] for c in cfg.controllers]

    # tune I on the nominal rod (tuning trajectory)
    t0 = time.perf_counter()
    tg_tune = tuning_trajectory(cfg.n_steps)
    gains = np.asarray(cfg.integral_gains, float)
    tune_names = [f"tune_g{g}_t{k}" for g in range(len(gains)) for k in range(cfg.tune_trials)]
    tune_tasks = [dict(e_pa=10e3, nu=0.5, seed=10_000 + seed * 100 + k, targets=tg_tune, specs=[cc_spec(g)],
                       n_elements=cfg.n_elements, safety=cfg.safety) for g in gains for k in range(cfg.tune_trials)]
    tune = _runs(store, tune_names, tune_tasks, cfg, "tune CC", progress)
    err_tune = np.array([step_errors_pct(np.asarray(r["CC"]["tips"])[:, None], tg_tune).mean() for r in tune])
    err_tune = err_tune.reshape(len(gains), cfg.tune_trials).mean(axis=1)
    best = int(np.argmin(np.where(np.isfinite(err_tune), err_tune, np.inf)))
    lap("tune_cc", t0)

    # the test on the rods
    t0 = time.perf_counter()
    _, e_all, nu_all = arm_grid()
    arm_idx = [int(a) for a in cfg.arms]
    tg = evaluation_trajectory(cfg.n_steps)
    test_names = [f"test_a{a}_t{k}" for a in arm_idx for k in range(cfg.n_trials)]
    test_tasks = [dict(e_pa=float(e_all[a]), nu=float(nu_all[a]), seed=seed * 1000 + a * 10 + k, targets=tg,
                       specs=specs(gains[best]), n_elements=cfg.n_elements, safety=cfg.safety)
                  for a in arm_idx for k in range(cfg.n_trials)]
    test = _runs(store, test_names, test_tasks, cfg, "rods", progress)
    lap("test", t0)

    q = {c: np.array([r[c]["tips"] for r in test], np.float64).reshape(len(arm_idx), cfg.n_trials, -1)
         for c in cfg.controllers}
    err = {c: step_errors_pct(q[c][..., None], tg[None, None]) for c in cfg.controllers}
    out: dict[str, Any] = {c: _summary(err[c].reshape(-1, cfg.n_steps)) for c in cfg.controllers}
    out["per_arm"] = [{"E_pa": float(e_all[a]), "nu": float(nu_all[a]),
                       **{c: _summary(err[c][i]) for c in cfg.controllers}} for i, a in enumerate(arm_idx)]
    out["paper"] = {k: {"mean": m, "std": s} for k, (m, s) in PAPER_SIM_STUDY.items()}
    out["definition"] = ARM_ERROR_DEFINITION
    figure = None
    if store.dir is not None:
        figure = str(_plot(store.dir / "elastica_study.png", tg, {c: q[c] for c in ("Hybrid", "CC") if c in q},
                           e_all[arm_idx], nu_all[arm_idx]))
    out["figure"] = figure
    timing["total"] = round(time.perf_counter() - t_start, 1)
    out["config"] = {
        "quick": quick if config is None else None, "seed": seed, **cfg.record(),
        "plant": f"ElasticaArm(n_elements={cfg.n_elements}, safety={cfg.safety}) (PyElastica Cosserat rod)",
        "cc": {"identified": model.as_dict(), "integral_gain_per_max_torque": float(gains[best]),
               "tuning_errors_pct": dict(zip([f"{g:g}" for g in gains], [round(float(e), 3) for e in err_tune]))},
        "lstm_result": {"test_error_pct": tr.test_error_pct, "val_error_pct": tr.val_error_pct,
                        "epochs_run": tr.epochs_run, "best_epoch": tr.best_epoch},
        "timing_s": timing,
    }
    line = ", ".join(f"{c} {out[c]['mean']:.2f} +- {out[c]['std']:.2f} %" for c in cfg.controllers)
    say(f"[elastica_study] {line} (paper: hybrid 2.8 +- 3.4, CC 3.0 +- 3.9); total {timing['total']:.1f} s")
    return out
