"""Early stopping over a model axis: the bookkeeping every vmapped training loop of :mod:`jaxsoft.learn` shares.

Each of ``N`` models trained together keeps its own best validation loss, the epoch of it, the epochs since
it, whether it still trains, and the parameters of its best epoch. A model stops after ``patience`` epochs
without a new best; a non-finite validation loss is never a new best. A model that has stopped is never
updated again (its best parameters stay those of its best epoch, whatever the still-training models do).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


@jax.jit
def select_models(take_new, new, old):
    """Per model (leading axis of every leaf): ``new`` where ``take_new`` else ``old``."""
    return jax.tree_util.tree_map(
        lambda n, o: jnp.where(take_new.reshape((-1,) + (1,) * (n.ndim - 1)), n, o), new, old
    )


class EarlyStopping:
    """Per-model early stopping for ``n_models`` models trained together.

    Args:
        variables: the models' initial parameters (every leaf with the leading model axis); the best so far
            until a model's first finite validation loss.
        patience: epochs without a new best validation loss after which a model stops (at least 1).
        max_epochs: the epoch budget; a model that never stops has ``stopped_at == max_epochs``.

    Attributes (numpy, shape ``(n_models,)``): ``best_val``, ``best_epoch`` (1-based; 0 before any best),
    ``since_best``, ``active``, ``stopped_at``; ``best_variables``: the parameters of each model's best epoch.

    Examples:
        >>> import numpy as np
        >>> stop = EarlyStopping({"w": np.zeros((2, 1))}, patience=1, max_epochs=10)
        >>> stop.update(1, np.array([1.0, 1.0]), {"w": np.ones((2, 1))}).tolist()
        [True, True]
        >>> stop.update(2, np.array([0.5, 2.0]), {"w": 2 * np.ones((2, 1))}).tolist()
        [True, False]
        >>> stop.active.tolist(), stop.stopped_at.tolist(), stop.best_epoch.tolist()
        ([True, False], [10, 2], [2, 1])
    """

    def __init__(self, variables, *, patience: int, max_epochs: int):
        n = int(jax.tree_util.tree_leaves(variables)[0].shape[0])
        if int(patience) < 1:
            raise ValueError(f"patience must be at least 1, got {patience}")
        self.patience = int(patience)
        self.best_val = np.full(n, np.inf)
        self.best_epoch = np.zeros(n, int)
        self.since_best = np.zeros(n, int)
        self.active = np.ones(n, bool)
        self.stopped_at = np.full(n, int(max_epochs))
        self.best_variables = variables

    def update(self, epoch: int, val, variables) -> np.ndarray:
        """Record epoch ``epoch``'s validation losses ``val`` (``(n_models,)``) and parameters; returns which
        models improved (a subset of those active before this call). Models out of patience stop here."""
        val = np.asarray(val, np.float64)
        improved = self.active & (val < self.best_val)
        self.best_variables = select_models(jnp.asarray(improved), variables, self.best_variables)
        self.best_val = np.where(improved, val, self.best_val)
        self.best_epoch = np.where(improved, int(epoch), self.best_epoch)
        self.since_best = np.where(improved, 0, self.since_best + self.active)
        newly = self.active & (self.since_best >= self.patience)
        self.stopped_at = np.where(newly, int(epoch), self.stopped_at)
        self.active = self.active & ~newly
        return improved

    @property
    def stopped_early(self) -> np.ndarray:
        """Which models stopped before the budget ran out."""
        return ~self.active

    def epochs_run(self, epochs_done: int) -> np.ndarray:
        """Each model's trained epochs after ``epochs_done`` epochs of the loop."""
        return np.minimum(np.where(self.active, int(epochs_done), self.stopped_at), int(epochs_done))
