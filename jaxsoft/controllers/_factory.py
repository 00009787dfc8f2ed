"""The paper's hybrid controller in one call: an LSTM (offline) blended with the kinematics controller
(online), Eq. 5. Every study, benchmark and the rig assemble it here."""

from __future__ import annotations

from typing import Any

from ._hybrid import HybridController, HybridParams, hybrid_params
from ._kinematics import KinematicsController
from ._lstm import LSTMConfig, LSTMController

__all__ = ["make_hybrid"]


def make_hybrid(
    lstm_config: LSTMConfig,
    lstm_params: Any,
    *,
    kinematics: KinematicsController | None = None,
    kinematics_params: Any = None,
    w: Any = 0.1,
    switch_step: Any = None,
    pos_scale: float | None = None,
) -> tuple[HybridController, HybridParams]:
    """The hybrid ``a = w a_K + (1 - w) a_LSTM`` and its validated parameters.

    Args:
        lstm_config: the offline network's configuration (e.g. from :func:`jaxsoft.load_checkpoint`).
        lstm_params: the offline network's ``LSTMParams`` (weights and normalisation), e.g. from
            :func:`jaxsoft.load_checkpoint` or :func:`jaxsoft.train_lstm`.
        kinematics: the online controller (default: ``KinematicsController`` with the LSTM's dims).
        kinematics_params: its parameters (default: ``kinematics.default_params(pos_scale)``).
        w: weight of the kinematics action in ``[0, 1]``; a scalar or one value per run.
        switch_step: tick from which ``w = 1`` (Table 4's ablation); ``None`` never.
        pos_scale: the plant's position units per normalised unit (its working space's half-side, e.g.
            ``plant_entry(name).position_scale``); required unless ``kinematics_params`` is given.

    Returns:
        ``(controller, params)``: the ``HybridController`` and its ``HybridParams`` (the LSTM's and the
        online controller's parameters, ``w`` and ``switch_step``; with a vector ``w`` each field has
        one value per run).

    Examples:
        >>> import jaxsoft
        >>> config, lstm_params, _ = jaxsoft.load_checkpoint("runs/lstm/lstm.msgpack")
        >>> controller, params = jaxsoft.make_hybrid(config, lstm_params, w=0.1, pos_scale=30.47)  # mm
        >>> host = jaxsoft.HostController(controller, params)      # or jaxsoft.closed_loop(...)
    """
    if kinematics is None:
        kinematics = KinematicsController(obs_dim=lstm_config.obs_dim, act_dim=lstm_config.act_dim)
    if kinematics_params is None:
        kinematics_params = kinematics.default_params(pos_scale)
    controller = HybridController(LSTMController(lstm_config), kinematics)
    return controller, hybrid_params(lstm_params, kinematics_params, w, switch_step)
