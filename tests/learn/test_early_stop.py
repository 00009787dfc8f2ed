"""The per-model early stopping shared by train_lstm_group and train_population."""

import numpy as np
import pytest

from jaxsoft.learn._early_stop import EarlyStopping


def _vars(value, n=3):
    return {"w": np.full((n, 2), float(value))}


def test_each_model_stops_after_its_own_patience_and_keeps_its_best_epoch():
    stop = EarlyStopping(_vars(0), patience=2, max_epochs=10)
    # model 0 improves every epoch; model 1 only at epoch 1; model 2 at epochs 1 and 3
    losses = [[3.0, 1.0, 2.0], [2.0, 1.5, 2.5], [1.0, 1.2, 1.0], [0.5, 1.1, 1.9], [0.4, 0.1, 1.8]]
    improved = [stop.update(ep, val, _vars(ep)).tolist() for ep, val in enumerate(losses, start=1)]
    assert improved[0] == [True, True, True]
    assert improved[1] == [True, False, False]
    assert improved[2] == [True, False, True]
    # model 1 ran out of patience at epoch 3: its later (lower) loss is not a new best
    assert improved[4] == [True, False, False]
    assert stop.stopped_at.tolist() == [10, 3, 5]
    assert stop.active.tolist() == [True, False, False]
    assert stop.best_epoch.tolist() == [5, 1, 3]
    np.testing.assert_array_equal(stop.best_variables["w"][:, 0], [5.0, 1.0, 3.0])
    assert stop.epochs_run(5).tolist() == [5, 3, 5]
    assert stop.stopped_early.tolist() == [False, True, True]


def test_a_non_finite_loss_is_never_a_best():
    stop = EarlyStopping(_vars(0, n=2), patience=1, max_epochs=4)
    assert stop.update(1, [np.nan, 1.0], _vars(1, n=2)).tolist() == [False, True]
    assert stop.best_epoch.tolist() == [0, 1]
    assert stop.active.tolist() == [False, True]
    np.testing.assert_array_equal(stop.best_variables["w"][:, 0], [0.0, 1.0])


def test_patience_below_one_is_refused():
    with pytest.raises(ValueError, match="patience must be at least 1"):
        EarlyStopping(_vars(0), patience=0, max_epochs=3)
