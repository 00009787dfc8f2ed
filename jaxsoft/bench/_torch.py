"""Baseline (b) of ``jaxsoft bench``: the hybrid controller as the paper's authors ran it, in eager PyTorch.

Optional: needs the ``bench`` extra (``pip install -e ".[bench]"``, a CPU build of torch); without it the
functions here say so instead of failing (:func:`torch_available`).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from ._setup import ClosedLoopSetup, _robots_and_targets

__all__ = ["TorchEagerHybrid", "torch_available", "torch_eager_throughput"]


def torch_available() -> tuple[bool, str | None]:
    """``(True, None)`` if PyTorch imports, else ``(False, reason)``."""
    try:
        import torch  # noqa: F401
    except ImportError as exc:
        return False, f"torch is not installed (pip install -e '.[bench]'): {exc}"
    return True, None


class TorchEagerHybrid:
    """The hybrid controller as the paper's authors ran it: eager PyTorch, one robot, one tick at a time.

    Per tick: one ``torch.nn.LSTM`` forward on the ``window`` history (batch 1, no grad), then ``K`` refitted
    by ``fit_steps`` Adam steps (fresh optimiser, warm-started from the previous ``K``) on the mean squared
    residual of ``P ~ K A`` over the last ``history`` pairs, then ``action_steps`` Adam steps on
    ``||target - K a||^2`` from the previous action (both at ``lr``), the blend ``w a_K + (1 - w) a_LSTM``
    clipped to [-1, 1]. Positions are normalised as in :mod:`jaxsoft.controllers._kinematics`. The weights can be
    copied from a jaxsoft :class:`~jaxsoft.controllers._lstm.LSTMParams` (:meth:`load_jax_params`), so the eager LSTM
    computes exactly what the JAX one does.
    """

    def __init__(self, config, w: float = 0.1, history: int = 5, fit_steps: int = 5, action_steps: int = 5,
                 lr: float = 0.02, pos_scale: float | None = None, threads: int | None = None):
        import torch

        self.torch = torch
        if threads:
            torch.set_num_threads(int(threads))
        self.config = config
        self.w, self.history, self.fit_steps, self.action_steps, self.lr = w, history, fit_steps, action_steps, lr
        if pos_scale is None:
            from ..plants._robots import WORKSPACE_HALF_SIDE_MM

            pos_scale = WORKSPACE_HALF_SIDE_MM
        self.pos_scale = pos_scale
        self.lstm = torch.nn.LSTM(config.features, config.hidden, num_layers=config.layers, batch_first=True,
                                  dropout=config.dropout if config.layers > 1 else 0.0)
        self.head = torch.nn.Linear(config.hidden, config.act_dim)
        self.lstm.eval()
        self.head.eval()
        self.norm = (np.zeros(config.obs_dim), np.ones(config.obs_dim), np.zeros(config.act_dim),
                     np.ones(config.act_dim))

    def load_jax_params(self, params) -> None:
        """Copy the weights and normalisation of a jaxsoft ``LSTMParams`` (PyTorch gate order i, f, g, o)."""
        torch = self.torch
        p = params.variables["params"]
        with torch.no_grad():
            for layer in range(self.config.layers):
                getattr(self.lstm, f"weight_ih_l{layer}").copy_(torch.tensor(np.asarray(p[f"w_in_{layer}"]).T))
                getattr(self.lstm, f"weight_hh_l{layer}").copy_(torch.tensor(np.asarray(p[f"w_h_{layer}"]).T))
                getattr(self.lstm, f"bias_ih_l{layer}").copy_(torch.tensor(np.asarray(p[f"b_{layer}"])))
                getattr(self.lstm, f"bias_hh_l{layer}").zero_()
            self.head.weight.copy_(torch.tensor(np.asarray(p["head"]["kernel"]).T))
            self.head.bias.copy_(torch.tensor(np.asarray(p["head"]["bias"])))
        self.norm = tuple(np.asarray(x, np.float64) for x in params.norm)

    def lstm_action(self, positions: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Eq. 2: ``positions (window + 1, obs)`` ``p_{t-W+1} .. p_{t+1}``, ``actions (window, act)``."""
        torch = self.torch
        pm, ps, am, as_ = self.norm
        pn = (positions - pm) / ps
        an = (actions - am) / as_
        x = np.concatenate([pn[1:], pn[:-1], an], axis=-1)[None].astype(np.float32)
        with torch.no_grad():
            out, _ = self.lstm(torch.from_numpy(x))
            a = self.head(out[0, -1]).numpy()
        return a * as_ + am

    def reset(self, first_observation) -> None:
        W, obs, act = self.config.window, self.config.obs_dim, self.config.act_dim
        self.pos_hist = np.repeat(np.asarray(first_observation, np.float64)[None], W, axis=0)
        self.act_hist = np.zeros((W, act))
        self.K = self.torch.eye(obs, act)
        self.kin_pos = np.zeros((0, obs))
        self.kin_act = np.zeros((0, act))
        self.prev_action = np.zeros(act)
        self.t = 0

    def _adam(self, x0, loss_fn, steps):
        torch = self.torch
        x = x0.clone().detach().requires_grad_(True)
        opt = torch.optim.Adam([x], lr=self.lr)
        for _ in range(steps):
            opt.zero_grad()
            loss = loss_fn(x)
            loss.backward()
            opt.step()
        return x.detach()

    def step(self, observation, target) -> np.ndarray:
        torch = self.torch
        obs = np.asarray(observation, np.float64)
        self.pos_hist = np.concatenate([self.pos_hist[1:], obs[None]])
        positions = np.concatenate([self.pos_hist, np.asarray(target, np.float64)[None]])
        a_lstm = np.clip(self.lstm_action(positions, self.act_hist), -1.0, 1.0)
        if self.t > 0:
            self.kin_pos = np.concatenate([self.kin_pos, (obs / self.pos_scale)[None]])[-self.history:]
            self.kin_act = np.concatenate([self.kin_act, self.prev_action[None]])[-self.history:]
        if len(self.kin_pos):
            P = torch.tensor(self.kin_pos, dtype=torch.float32)
            A = torch.tensor(self.kin_act, dtype=torch.float32)
            self.K = self._adam(self.K, lambda K: torch.mean(torch.sum((P - A @ K.T) ** 2, dim=1)), self.fit_steps)
        tgt = torch.tensor(np.asarray(target) / self.pos_scale, dtype=torch.float32)
        a0 = torch.tensor(self.prev_action, dtype=torch.float32)
        a_k = self._adam(a0, lambda a: torch.sum((tgt - self.K @ a) ** 2), self.action_steps).numpy()
        a = np.clip(self.w * np.clip(a_k, -1, 1) + (1 - self.w) * a_lstm, -1.0, 1.0)
        self.act_hist = np.concatenate([self.act_hist[1:], a[None]])
        self.prev_action = a
        self.t += 1
        return a


def torch_eager_throughput(setup: ClosedLoopSetup, robots: int, ticks: int, threads: int = 1) -> dict:
    """Baseline (b): robot-steps/s of :class:`TorchEagerHybrid` closing the loop on the same plant, one
    robot and one tick at a time; the plant is the jitted per-robot JAX step (numpy in, numpy out). The
    controller's share of the time is reported apart. ``threads`` torch intra-op threads: 1 by default, the
    fastest setting for batch-1 eager work (with 2 threads on a busy 2-core machine a tick took 5x longer)."""
    ok, reason = torch_available()
    if not ok:
        return {"available": False, "reason": reason}
    import torch

    ctrl = TorchEagerHybrid(setup.lstm_config, w=setup.w, threads=threads)
    ctrl.load_jax_params(setup.ctrl_params.offline)
    pop, keys, targets = _robots_and_targets(robots, ticks)
    plant = setup.plant
    plant_step = jax.jit(plant.step)
    targets = np.asarray(targets)

    def one_robot(r):
        robot = jax.tree_util.tree_map(lambda x: x[r], pop)
        state = plant.init(robot)
        obs = np.asarray(plant.position(robot, state))
        ctrl.reset(obs)
        tick_keys = jax.random.split(keys[r], ticks)
        ctrl_s = 0.0
        for t in range(ticks):
            c0 = time.perf_counter()
            a = ctrl.step(obs, targets[t])
            ctrl_s += time.perf_counter() - c0
            state, o = plant_step(robot, state, jnp.asarray(a, jnp.float32), tick_keys[t])
            obs = np.asarray(o)
        return ctrl_s

    one_robot(0)  # warm-up: compiles the plant step, first torch calls
    t0 = time.perf_counter()
    ctrl_s = sum(one_robot(r) for r in range(robots))
    total = time.perf_counter() - t0
    return {
        "available": True,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "robots": robots,
        "ticks": ticks,
        "robot_steps_per_s": robots * ticks / total,
        "controller_only_steps_per_s": robots * ticks / ctrl_s,
        "median_s": round(total, 4),
    }
