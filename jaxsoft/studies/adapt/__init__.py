"""Beyond the paper: the adaptive hybrid weight, gradients of the tracking error w.r.t. ``w``, and the LSTM
fine-tuned through the plant population.

:func:`run_adapt_study` returns one JSON-ready dict (see docs/concepts/adaptive.md for every field):

* evaluation on the named robots and ``variants`` beta-like variants (trajectories x trials, the same plant
  noise key for every controller of a run): the LSTM alone, the fixed hybrid on a grid of ``w`` (the paper's
  0.1 among them), the best fixed ``w`` of the population, the hindsight oracle (the best grid ``w`` per robot
  and trajectory), the adaptive hybrid; per named robot each of them; the goal checks;
* ``gradient_w``: ``jax.grad`` of the mean error of a whole rollout w.r.t. ``w`` and a per-tick schedule,
  checked against central finite differences; projected gradient descent on ``w`` per named robot and for
  the population (a subset of the variants), beside the grid optimum on the same runs;
* ``finetuned_lstm``: the LSTM fine-tuned on closed-loop tracking error through short rollouts (truncated
  BPTT) of randomly drawn variants along random reachable paths, before/after on held-out variants and on
  alpha*, beta*;
* ``w_trace``: ``w_t`` and the error of one adaptive run (for the figure).
"""


from ._config import AdaptConfig as AdaptConfig
from ._evaluate import tune_hyper as tune_hyper
from ._evaluate import w_trace as w_trace
from ._finetune import finetune_lstm as finetune_lstm
from ._gradients import ScheduledHybridController as ScheduledHybridController
from ._study import beyond_markdown as beyond_markdown
from ._study import beyond_summary as beyond_summary
from ._study import plot_w_trace as plot_w_trace
from ._study import run_adapt_study as run_adapt_study
