"""Every controller on every robot: the offline networks (LSTM, GRU), the online models (K, the Broyden
Jacobian, the RLS ARX model), the hybrid with each online part, and the CC model-based baseline, on the
four-chamber robots alpha0 / alpha* / beta* and trajectories A and B; with the kinematics window-and-units
study (Table 4's switch experiment for every fit), the Jacobian control-rate study, and the cost per step
of each controller (one robot and batched).

Every part but the cost runs once per plant model (``ControllersStudyConfig.plant_models``, the models of
``FourChamberRobot(model=...)``): alpha0's data are collected on that model, the networks trained and the
CC identified on them, and every closed loop runs on that model. The cost per step has no plant and runs
once.

:func:`run_controllers_study` returns one JSON-ready dict (``beyond.controllers`` of ``jaxsoft reproduce``)::

    {"config", "plant_models": [model, ...], "controllers": [row names],
     "plants": {model: {"networks", "cc", "table", "window", "rate"}},   # the sections that ran
     "cost", "wall_time_s", "k_fit_of_every_other_table"}


:func:`jaxsoft.studies._controllers_report.format_controllers_report` renders it as markdown. The
``jaxsoft controllers`` subcommand is the thin entry point. Every closed loop is a :func:`jaxsoft.loop.closed_loop_batch` over runs (robot x
trajectory x trial), with the same plant-noise keys for every controller (common random numbers), so
differences between rows are the controllers', not the noise's.

The fits of K. ``"paper (mm)"``: as the paper describes it, positions in millimetres, identity start, 5 +
5 Adam steps at lr 0.02 (``KinematicsController(solver="iterative")`` with ``default_params(units="mm")``);
``"normalised"``: the same solver with positions divided by the working space's half-side (the project's
default, used by every row of the controllers table); ``"ridge"``: the exact regularised fit and the
damped action solve.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError
from ._cc_baseline import alpha0_dataset as alpha0_dataset
from ._cc_baseline import identify_cc as identify_cc
from ._paper import ALPHAS, BETAS, paper_w

__all__ = ["ControllersStudyConfig", "run_controllers_study", "combine_controllers_results", "alpha0_dataset",
           "identify_cc", "SECTIONS"]

GROUPS = {"alpha0": ("alpha0",), "alpha*": ALPHAS, "beta*": BETAS}
SECTIONS = ("table", "window", "rate", "cost")
#: Rows of the table (and of the cost section), in order.
ROWS = ("LSTM", "Streaming LSTM", "GRU", "K", "Jacobian", "ARX", "Hybrid LSTM+K", "Hybrid LSTM+Jacobian",
        "Hybrid LSTM+ARX", "Hybrid streaming LSTM+K", "Hybrid GRU+K", "CC")
#: The offline networks: the study's name of each, and the rows that use it.
NETWORK_ROWS = {"LSTM": ("LSTM", "Hybrid LSTM+K", "Hybrid LSTM+Jacobian", "Hybrid LSTM+ARX"),
                "Streaming LSTM": ("Streaming LSTM", "Hybrid streaming LSTM+K"),
                "GRU": ("GRU", "Hybrid GRU+K")}
#: The paper's Table 4 (alpha1, trajectory B, kinematics only from the switch step), mean and std in %.
PAPER_TABLE4 = {"100": (8.7, 7.5), "200": (6.1, 5.6), "300": (5.1, 3.9), "350": (3.9, 2.5)}
PAPER_TABLE4_HYBRID = 4.1
KFITS = ("paper (mm)", "normalised", "ridge")


@dataclasses.dataclass(frozen=True)
class ControllersStudyConfig:
    """Everything that fixes the study's numbers.

    Attributes:
        quick: the reduced smoke version.
        seed: master seed (dataset, training, plant noise).
        n_samples: samples collected from alpha0 for the networks and the CC identification.
        period_s: control period of data collection and of the table (s).
        lstm, stream, gru: the offline networks, as Table 1 labels (``stream-`` prefix for the streaming LSTM,
            which carries its state from tick to tick and so can hold memory older than its window; ``gru-``
            for the GRU).
        max_epochs, patience: training budget of each network (Adam 1e-3, batch 64).
        trials: trials per robot and trajectory.
        n_targets: targets of trajectories A and B.
        windows: (position, action) pairs in the K fit for the window study.
        switch_steps: Table 4's switch steps.
        rates: ``(label, period_s)`` of the Jacobian rate study.
        cost_batch: robots of the batched cost measurement.
        cost_repeats: timed repeats (the median is reported).
        cc_steps: Adam steps of the CC identification.
        sections: which parts to run (subset of ``SECTIONS``).
        plant_models: the four-chamber plant models to run the study on (``FourChamberRobot(model=...)``,
            names from ``jaxsoft.plants._pneumatic.MODELS``), in report order.
        rows: the controllers of the table and the cost section (subset of ``ROWS``, kept in ``ROWS``'
            order; the window and rate studies always use the LSTM, K and the Jacobian).
    """

    quick: bool = False
    seed: int = 0
    n_samples: int = 20000
    period_s: float = 0.3
    lstm: str = "4-10-128-0.1"
    gru: str = "gru-4-10-128-0.1"
    stream: str = "stream-4-10-128-0.1"
    max_epochs: int = 8
    patience: int = 5
    trials: int = 3
    n_targets: int = 400
    windows: tuple = (3, 5, 10, 20)
    switch_steps: tuple = (100, 200, 300, 350)
    rates: tuple = (("4Hz", 0.25), ("3.3Hz", 0.3), ("2.5Hz", 0.4))
    cost_batch: int = 64
    cost_repeats: int = 7
    cc_steps: int = 1500
    sections: tuple = SECTIONS
    plant_models: tuple = ("line", "quasi_static")
    rows: tuple = ROWS

    def __post_init__(self):
        from ..controllers._lstm import LSTMConfig
        from ..plants._pneumatic import MODELS, resolve_model

        models = (self.plant_models,) if isinstance(self.plant_models, str) else tuple(self.plant_models)
        models = tuple(resolve_model(m) if isinstance(m, str) else m for m in models)
        bad = [m for m in models if m not in MODELS]
        if not models or bad or len(set(models)) != len(models):
            raise ConfigError(f"controllers study field 'plant_models' must list distinct plant models from "
                              f"{', '.join(MODELS)}, got {self.plant_models!r}"
                              + (f" (unknown: {', '.join(map(repr, bad))})" if bad else ""))
        object.__setattr__(self, "plant_models", models)

        for name in ("n_samples", "max_epochs", "patience", "trials", "n_targets", "cost_batch", "cost_repeats",
                     "cc_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ConfigError(f"controllers study field '{name}' must be an integer >= 1, got {v!r}")
        if not (np.isfinite(self.period_s) and self.period_s > 0):
            raise ConfigError(f"controllers study field 'period_s' must be > 0, got {self.period_s!r}")
        lstm, gru, stream = (LSTMConfig.from_label(x) for x in (self.lstm, self.gru, self.stream))
        if lstm.cell != "lstm" or lstm.streaming or gru.cell != "gru" or not stream.streaming:
            raise ConfigError(f"'lstm' must name a window LSTM, 'gru' a GRU (gru-...) and 'stream' a streaming LSTM "
                              f"(stream-...), got {self.lstm!r}, {self.gru!r}, {self.stream!r}")
        bad_rows = [r for r in self.rows if r not in ROWS]
        if bad_rows or not self.rows:
            raise ConfigError(f"controllers study field 'rows' must list controllers from {', '.join(ROWS)}, "
                              f"got {self.rows!r}")
        object.__setattr__(self, "rows", tuple(r for r in ROWS if r in self.rows))
        bad = [s for s in self.sections if s not in SECTIONS]
        if bad:
            raise ConfigError(f"unknown sections {bad}; allowed: {', '.join(SECTIONS)}")
        if any(int(w) < 1 for w in self.windows):
            raise ConfigError(f"windows must be integers >= 1, got {self.windows!r}")
        if any(not (0 <= int(s) < self.n_targets) for s in self.switch_steps):
            raise ConfigError(f"switch_steps must lie in [0, n_targets = {self.n_targets}), got {self.switch_steps!r}")
        if self.n_samples < 200:
            raise ConfigError(f"n_samples must be >= 200 (train / validation / test split), got {self.n_samples}")

    @classmethod
    def quick_config(cls, **overrides) -> "ControllersStudyConfig":
        base = dict(quick=True, n_samples=1200, lstm="1-10-32-0.1", gru="gru-1-10-32-0.1",
                    stream="stream-1-10-32-0.1", max_epochs=3, trials=1,
                    cost_batch=16, cost_repeats=3, cc_steps=300)
        base.update(overrides)
        return cls(**base)


def _log(msg: str) -> None:
    print(f"[controllers] {msg}", file=sys.stderr, flush=True)


# --- building blocks ---------------------------------------------------------------------------------


def _train(c: ControllersStudyConfig, label: str, positions, actions):
    from ..controllers._lstm import LSTMConfig
    from ..learn._train import TrainConfig, train_lstm

    t0 = time.perf_counter()
    res = train_lstm(LSTMConfig.from_label(label), positions, actions,
                     TrainConfig(max_epochs=c.max_epochs, patience=c.patience, seed=c.seed), progress=True)
    _log(f"trained {label}: test error {res.test_error_pct:.2f} % in {time.perf_counter() - t0:.0f} s")
    return res


def kinematics(fit: str, history: int = 5):
    """``(controller, params)`` of K with one of the fits ``KFITS`` and ``history`` pairs."""
    from ..controllers._kinematics import KinematicsController
    from ..plants._robots import WORKSPACE_HALF_SIDE_MM

    if fit not in KFITS:
        raise ConfigError(f"unknown K fit {fit!r}; allowed: {', '.join(KFITS)}")
    ctrl = KinematicsController(history=int(history), solver="ridge" if fit == "ridge" else "iterative")
    return ctrl, ctrl.default_params(WORKSPACE_HALF_SIDE_MM, units="mm" if fit == "paper (mm)" else "normalised")


#: The study's labels of the online controllers and their registry names.
ONLINE = {"K": "kinematics", "Jacobian": "jacobian", "ARX": "arx"}


def online_controller(name: str):
    """``(controller, params)`` of an online controller by its label in this study (``K``, ``Jacobian``,
    ``ARX``), built by the controller registry for the four-chamber robot."""
    from ..controllers._registry import BuildSpec, build_controller
    from ..plants._robots import WORKSPACE_HALF_SIDE_MM

    if name not in ONLINE:
        raise ConfigError(f"unknown online controller {name!r}; allowed: {', '.join(ONLINE)}")
    return build_controller(ONLINE[name], BuildSpec(pos_scale=WORKSPACE_HALF_SIDE_MM))


def _hybrid(offline, online, w=0.1):
    from ..controllers._hybrid import HybridController, hybrid_params
    from ..controllers._lstm import LSTMController

    (cfg, net_params), (on_ctrl, on_params) = offline, online
    return HybridController(LSTMController(cfg), on_ctrl), hybrid_params(net_params, on_params, w)


def _keys(seed: int, specs: list[dict]):
    from ..loop._engine import run_keys
    from ..plants._robots import ROBOT_NAMES

    return run_keys(jax.random.PRNGKey(seed + 7919), [ROBOT_NAMES.index(s["robot"]) for s in specs],
                    [s["trial"] for s in specs], [{"A": 0, "B": 1}[s["traj"]] for s in specs])


def _closed_loops(c: ControllersStudyConfig, model: str, ctrl, params, specs: list[dict], period_s: float, label: str,
                  per_run: Callable[[dict], Any] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-step errors ``(len(specs), n_targets)`` (%) and actions ``(len(specs), n_targets, 2)`` of ``ctrl``
    on the runs ``specs`` (robot, traj, trial) in the plant model ``model``.

    ``per_run(spec) -> params`` gives per-run parameters (stacked, mapped over axis 0 except the offline
    network's weights); ``None``: ``params`` shared by every run.
    """
    from ..controllers._hybrid import HybridParams
    from ..loop._engine import run_grid
    from ..loop._metrics import step_errors_pct
    from ..plants._pneumatic import FourChamberRobot
    from ..plants._robots import named_robots
    from ..plants._trajectories import trajectory

    targets = np.stack([trajectory(s["traj"], c.n_targets) for s in specs]).astype(np.float32)
    robots = named_robots([s["robot"] for s in specs])
    if per_run is None:
        run_params, axes = params, None
    else:
        stacked = [per_run(s) for s in specs]
        if isinstance(params, HybridParams):
            online = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *[p.online for p in stacked])
            run_params = HybridParams(params.offline, online, jnp.stack([p.w for p in stacked]),
                                      jnp.stack([jnp.asarray(p.switch_step) for p in stacked]))
            axes = HybridParams(None, 0, 0, 0)
        else:
            run_params, axes = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *stacked), 0
    t0 = time.perf_counter()
    res = run_grid(FourChamberRobot(period_s=period_s, model=model), ctrl, robots, run_params, targets,
                   _keys(c.seed, specs), ctrl_axes=axes, chunk=len(specs))
    _log(f"[{model}] {label}: {len(specs)} runs x {c.n_targets} ticks at {period_s:g} s in {time.perf_counter() - t0:.1f} s")
    return step_errors_pct(res.positions, targets), np.asarray(res.actions)


def _specs(c: ControllersStudyConfig, robots, trajs=("A", "B")) -> list[dict]:
    return [dict(robot=r, traj=t, trial=k) for r in robots for t in trajs for k in range(c.trials)]


def _stats(errors: np.ndarray) -> dict:
    e = np.asarray(errors, np.float64).ravel()
    return {"mean": round(float(e.mean()), 3), "std": round(float(e.std()), 3), "n_steps": int(e.size)}


def _grouped(specs, errors, groups=GROUPS) -> dict:
    out = {}
    for g, robots in groups.items():
        for t in ("A", "B"):
            idx = [i for i, s in enumerate(specs) if s["robot"] in robots and s["traj"] == t]
            if idx:
                out[f"{g} {t}"] = _stats(errors[idx])
    return out


def _with_paper_w(params):
    """Per-run hybrid parameters with the paper's w (0.5 for beta3, 0.1 otherwise)."""
    return lambda s: params._replace(w=jnp.asarray(paper_w(s["robot"]), jnp.float32))


# --- the sections ------------------------------------------------------------------------------------


def _controllers(c, nets, cc) -> dict[str, tuple]:
    from ..controllers._lstm import LSTMController

    out = {}
    for net in ("LSTM", "Streaming LSTM", "GRU"):
        if net in nets:
            out[net] = (LSTMController(nets[net][0]), nets[net][1])
    for name in ("K", "Jacobian", "ARX"):
        out[name] = online_controller(name)
    if "LSTM" in nets:
        for name in ("K", "Jacobian", "ARX"):
            out[f"Hybrid LSTM+{name}"] = _hybrid(nets["LSTM"], online_controller(name))
    if "Streaming LSTM" in nets:
        out["Hybrid streaming LSTM+K"] = _hybrid(nets["Streaming LSTM"], online_controller("K"))
    if "GRU" in nets:
        out["Hybrid GRU+K"] = _hybrid(nets["GRU"], online_controller("K"))
    if cc is not None:
        out["CC"] = cc
    return {name: out[name] for name in c.rows if name in out}


def _section_table(c, model, controllers) -> dict:
    specs = _specs(c, ("alpha0",) + ALPHAS + BETAS)
    rows = {}
    for name, (ctrl, params) in controllers.items():
        per_run = _with_paper_w(params) if name.startswith("Hybrid") else None
        errors, _ = _closed_loops(c, model, ctrl, params, specs, c.period_s, f"table: {name}", per_run)
        rows[name] = _grouped(specs, errors)
    return {"rows": rows, "columns": [f"{g} {t}" for g in GROUPS for t in "AB"],
            "plant": f"four_chamber (FourChamberRobot(period_s={c.period_s:g}, model={model!r}), one-link PRB)",
            "hybrid_w": "0.1 (0.5 for beta3, as the paper's Table 2)", "k_fit": "normalised (the project's default)"}


def _section_window(c, model, nets) -> dict:
    """K fits x windows: the hybrid on alpha*, beta* x A, B, and Table 4's switch runs (alpha1, B)."""
    from ..controllers._hybrid import NEVER

    rows, table4, jitter = {}, {}, {}
    specs = _specs(c, ALPHAS + BETAS)
    sw_specs = [dict(robot="alpha1", traj="B", trial=k, switch=sw) for sw in (NEVER,) + tuple(c.switch_steps)
                for k in range(c.trials)]
    for solver_fits in (("paper (mm)", "normalised"), ("ridge",)):
        for window in c.windows:
            ctrl, hp = _hybrid(nets["LSTM"], kinematics(solver_fits[0], window))
            for fit in solver_fits:
                _, kp = kinematics(fit, window)
                per_run = lambda s, kp=kp, hp=hp: hp._replace(online=kp, w=jnp.asarray(paper_w(s["robot"]), jnp.float32),  # noqa: E731
                                                       switch_step=jnp.asarray(s.get("switch", NEVER), jnp.int32))
                errors, actions = _closed_loops(c, model, ctrl, hp, specs + sw_specs, c.period_s,
                                                f"window study: {fit}, {window} pairs", per_run)
                key = f"{fit}, {window} pairs"
                rows[key] = _grouped(specs, errors[: len(specs)], {"alpha*": ALPHAS, "beta*": BETAS})
                e_sw = errors[len(specs):]
                a_sw = actions[len(specs):]
                t4, jit = {}, {}
                for sw in (NEVER,) + tuple(c.switch_steps):
                    idx = [i for i, s in enumerate(sw_specs) if s["switch"] == sw]
                    name = "hybrid" if sw == NEVER else str(sw)
                    t4[name] = _stats(e_sw[idx])
                    start = 0 if sw == NEVER else sw
                    if sw != NEVER:
                        t4[name]["after_switch_mean"] = round(float(e_sw[idx][:, sw:].mean()), 3)
                    jit[name] = round(float(np.abs(np.diff(a_sw[idx][:, start:], axis=1)).mean()), 4)
                table4[key] = t4
                jitter[key] = jit
    return {"rows": rows, "table4": table4, "action_jitter_after_switch": jitter, "paper_table4": PAPER_TABLE4,
            "paper_table4_hybrid_alpha1": PAPER_TABLE4_HYBRID,
            "note": "hybrid LSTM+K, w = 0.1 (0.5 for beta3); table4: alpha1, trajectory B, kinematics only (w = 1) "
                    "from the switch step; action_jitter: mean |a_t - a_(t-1)| from the switch step on"}


def _section_rate(c, model, nets) -> dict:
    # alpha0's runs are kept (and left out of the groups) so that the runs at the table's period have the
    # table's shapes and reuse its compiled closed loops
    specs = _specs(c, ("alpha0",) + ALPHAS + BETAS)
    groups = {"alpha*": ALPHAS, "beta*": BETAS}
    rows = {}
    for name in ("K", "Jacobian"):
        for hybrid in (False, True):
            ctrl, params = _hybrid(nets["LSTM"], online_controller(name)) if hybrid else online_controller(name)
            per_run = _with_paper_w(params) if hybrid else None
            label = f"Hybrid LSTM+{name}" if hybrid else name
            for rate, period in c.rates:
                errors, actions = _closed_loops(c, model, ctrl, params, specs, float(period),
                                                f"rate study: {label} {rate}", per_run)
                row = _grouped(specs, errors, groups)
                row["action_jitter"] = round(float(np.abs(np.diff(actions, axis=1)).mean()), 4)
                rows.setdefault(label, {})[rate] = row
    return {"rows": rows, "rates": {r: p for r, p in c.rates},
            "note": "control periods 0.25 / 0.3 / 0.4 s; LSTM trained at the study's period only"}


def _time(fn, args, repeats: int) -> tuple[float, float]:
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return compile_s, float(np.median(times))


def _section_cost(c, controllers) -> dict:
    """Per-step cost of each controller's step (no plant): one robot and ``cost_batch`` robots, a
    ``lax.scan`` of ``ticks`` steps, compile time apart, median of ``cost_repeats``; ratio to K."""
    from ..controllers._interface import HostController

    ticks = 100
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.uniform(-20, 20, (c.cost_batch, ticks, 2)), jnp.float32)
    tgt = jnp.asarray(rng.uniform(-20, 20, (c.cost_batch, ticks, 2)), jnp.float32)
    out = {}
    for name, (ctrl, params) in controllers.items():
        def run(o, t, ctrl=ctrl, params=params):
            state = ctrl.init(params, o[0])
            body = lambda s, x: ctrl.step(params, s, x[0], x[1])  # noqa: E731
            return jax.lax.scan(body, state, (o, t))[1]

        single = jax.jit(run)
        batched = jax.jit(jax.vmap(run))
        c1, t1 = _time(single, (obs[0], tgt[0]), c.cost_repeats)
        cb, tb = _time(batched, (obs, tgt), c.cost_repeats)
        host = HostController(ctrl, params)
        host(np.asarray(obs[0, 0]), np.asarray(tgt[0, 0]))
        lat = []
        for i in range(1, ticks):
            t0 = time.perf_counter()
            host(np.asarray(obs[0, i]), np.asarray(tgt[0, i]))
            lat.append(time.perf_counter() - t0)
        out[name] = {"one_robot_us_per_step": round(1e6 * t1 / ticks, 2),
                     "batched_us_per_robot_step": round(1e6 * tb / ticks / c.cost_batch, 3),
                     "host_call_us": round(1e6 * float(np.median(lat)), 1),
                     "compile_s": round(c1, 2), "compile_batched_s": round(cb, 2)}
    base = out.get("K")
    if base:
        for v in out.values():
            v["one_robot_vs_K"] = round(v["one_robot_us_per_step"] / base["one_robot_us_per_step"], 2)
            v["batched_vs_K"] = round(v["batched_us_per_robot_step"] / base["batched_us_per_robot_step"], 2)
    return {"rows": out, "batch": c.cost_batch, "ticks": ticks, "device": jax.devices()[0].device_kind,
            "definition": "controller step only (no plant): a jitted lax.scan of ticks steps, median of repeats "
                          "with block_until_ready, compile apart; batched: vmap over batch robots, per robot-step; "
                          "host_call: one HostController call (numpy in/out, dispatch included), median"}


def _networks_needed(c: ControllersStudyConfig) -> set[str]:
    """The offline networks the configured rows and sections use (the window and rate studies use the LSTM)."""
    need = {n for n, rows in NETWORK_ROWS.items() if set(rows) & set(c.rows)}
    if {"window", "rate"} & set(c.sections):
        need.add("LSTM")
    return need


def _networks(c: ControllersStudyConfig, model: str, positions, actions, lstm, checkpoint_dir) -> tuple[dict, dict]:
    """``(nets, networks)``: the LSTM and the GRU of one plant model (``lstm`` given or trained here) and
    their Table 1-style records."""
    from ..learn._train import evaluate

    nets, networks = {}, {}
    for name, label in (("LSTM", c.lstm), ("Streaming LSTM", c.stream), ("GRU", c.gru)):
        if name not in _networks_needed(c):
            continue
        if name == "LSTM" and lstm is not None:
            nets[name] = tuple(lstm)
            ev = evaluate(lstm[0], lstm[1], positions, actions)
            networks[name] = {"label": lstm[0].label, "test_error_pct": None, "epochs_run": None,
                              "whole_run_error_pct": round(float(ev["error_pct"]), 3), "train_time_s": None,
                              "source": "given (error over the whole run, not the test split)"}
            continue
        _log(f"[{model}] training {label}")
        res = _train(c, label, positions, actions)
        nets[name] = (res.config, res.params)
        if checkpoint_dir is not None:
            from ..learn._checkpoint import save_checkpoint

            save_checkpoint(f"{checkpoint_dir}/{model}/{name.lower().replace(' ', '_')}.msgpack", res.config, res.params,
                            extra={**res.summary(), "plant_model": model})
        networks[name] = {"label": label, "test_error_pct": round(res.test_error_pct, 3),
                          "val_error_pct": round(res.val_error_pct, 3), "epochs_run": res.epochs_run,
                          "train_time_s": round(res.train_time_s, 1), "source": "trained here"}
    return nets, networks


def _one_model(c: ControllersStudyConfig, model: str, dataset, lstm, checkpoint_dir) -> tuple[dict, dict]:
    """Every section but the cost on one plant model: ``(record, controllers)``."""
    from ..plants._pneumatic import FourChamberRobot

    t0 = time.perf_counter()
    if dataset is None:
        _log(f"[{model}] collecting {c.n_samples} samples from alpha0 at {c.period_s:g} s")
        positions, actions = alpha0_dataset(FourChamberRobot(period_s=c.period_s, model=model), c.seed, c.n_samples)
        source = f"collected here (alpha0, seed {c.seed})"
    else:
        positions, actions = (np.asarray(x) for x in dataset)
        source = "given"
    nets, networks = _networks(c, model, positions, actions, lstm, checkpoint_dir)
    cc, cc_info = identify_cc(FourChamberRobot(period_s=c.period_s, model=model), positions, actions,
                              steps=c.cc_steps, seed=c.seed, log=_log)
    controllers = _controllers(c, nets, cc)
    rec = {"dataset": {"n_samples": int(actions.shape[0]), "source": source}, "networks": networks, "cc": cc_info}
    if "table" in c.sections:
        rec["table"] = _section_table(c, model, controllers)
    if "window" in c.sections:
        rec["window"] = _section_window(c, model, nets)
    if "rate" in c.sections:
        rec["rate"] = _section_rate(c, model, nets)
    rec["wall_time_s"] = round(time.perf_counter() - t0, 1)
    return rec, controllers


def run_controllers_study(config: ControllersStudyConfig | None = None, *, datasets: dict | None = None,
                          lstms: dict | None = None, checkpoint_dir=None) -> dict:
    """Run the study (see the module docstring for the returned layout).

    Args:
        config: the study's configuration (default: the full one, both plant models).
        datasets: per plant model, ``(positions (T + 1, 2), actions (T, 2))`` of alpha0 on that model to train
            on and identify from (e.g. ``jaxsoft reproduce``'s); a model missing here is collected from
            ``config``.
        lstms: per plant model, ``(LSTMConfig, LSTMParams)`` of an LSTM already trained on that model's dataset
            (e.g. reproduce's); a model missing here is trained here. The GRU is always trained here, with
            the same data and budget.
        checkpoint_dir: if given, the networks trained here are saved there
            (``<model>/lstm.msgpack``, ``<model>/streaming_lstm.msgpack``, ``<model>/gru.msgpack``).
    """
    c = config or ControllersStudyConfig()
    datasets, lstms = dict(datasets or {}), dict(lstms or {})
    unknown = sorted((set(datasets) | set(lstms)) - set(c.plant_models))
    if unknown:
        raise ConfigError(f"datasets / lstms given for plant models {unknown} that the study does not run "
                          f"(plant_models: {', '.join(c.plant_models)})")
    t_start = time.perf_counter()
    plants, controllers = {}, {}
    for model in c.plant_models:
        plants[model], controllers = _one_model(c, model, datasets.get(model), lstms.get(model), checkpoint_dir)
    out = {"config": dataclasses.asdict(c), "plant_models": list(c.plant_models), "controllers": list(controllers),
           "k_fit_of_every_other_table": "normalised: iterative (5 + 5 Adam steps, lr 0.02), positions / 30.47 mm",
           "plants": plants}
    if "cost" in c.sections:
        # the step of each controller is the same function of its parameters on every plant model: the
        # last model's controllers stand for all
        out["cost"] = _section_cost(c, controllers)
    out["wall_time_s"] = round(time.perf_counter() - t_start, 1)
    return out


def combine_controllers_results(results: list[dict]) -> dict:
    """One study result from several of one plant model each (e.g. ``jaxsoft reproduce``'s per-model stages),
    in the given order; the first one's config, cost and shared keys, ``plant_models`` and ``plants`` of all."""
    if not results:
        raise ConfigError("combine_controllers_results needs at least one result")
    models = [m for r in results for m in r["plant_models"]]
    if len(set(models)) != len(models):
        raise ConfigError(f"combine_controllers_results: a plant model appears twice in {models}")
    out = dict(results[0])
    out["config"] = {**results[0]["config"], "plant_models": models}
    out["plant_models"] = models
    out["plants"] = {m: r["plants"][m] for r in results for m in r["plant_models"]}
    out["wall_time_s"] = round(sum(float(r.get("wall_time_s") or 0.0) for r in results), 1)
    return out
