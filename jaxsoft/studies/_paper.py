"""The paper's protocol for its named robots: which robots form each group, the hybrid's weight per robot
and Table 4's switch steps. The one place these rules are written; every study reads them from here."""

from __future__ import annotations

__all__ = ["ALPHAS", "BETA3_W", "BETAS", "PAPER_W", "SWITCH_STEPS", "paper_w"]

ALPHAS = ("alpha1", "alpha2", "alpha3")
BETAS = ("beta1", "beta2", "beta3")
SWITCH_STEPS = (100, 200, 300, 350)
#: The hybrid's weight of the kinematics action on every robot but beta3 (Eq. 5).
PAPER_W = 0.1
#: The weight the paper raised beta3's hybrid to (its LSTM alone erred over 10 %).
BETA3_W = 0.5


def paper_w(robot: str) -> float:
    """The paper's hybrid weight ``w`` on the named robot ``robot``: 0.5 on beta3, 0.1 on every other."""
    return BETA3_W if robot == "beta3" else PAPER_W
