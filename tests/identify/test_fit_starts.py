"""identify's several starting points (``FitConfig.start_valve_scales``): a few solver steps from each, in one
vmapped program, then on from the one of lowest loss; the choice, the losses and the steps are reported."""

import dataclasses

import jax
import numpy as np
import pytest

import jaxsoft
from jaxsoft import ConfigError
from jaxsoft.identify._fit import QUICK, fit_plant

TINY = dataclasses.replace(QUICK, windows=4, window=6, warmup=6, max_steps=4, screen_steps=2)


@pytest.fixture(scope="module")
def data():
    plant = jaxsoft.FourChamberRobot(period_s=0.3, model="memory")
    robot = jaxsoft.named_robot("alpha0")
    robot = robot._replace(valve_conductance=robot.valve_conductance * 2.0)  # pneumatics twice as fast
    a, p = jaxsoft.collect(plant, robot, jax.random.PRNGKey(3), n_samples=160)
    return np.asarray(a, np.float64), np.asarray(p, np.float64)


@pytest.mark.slow
def test_the_start_of_lowest_loss_is_chosen_and_reported(data):
    a, p = data
    fit, _ = fit_plant(a, p, period_s=0.3, model="memory",
                       config=dataclasses.replace(TINY, start_valve_scales=(1.0, 2.0, 0.5)))
    starts = fit.starts
    assert [s["valve_scale"] for s in starts] == [1.0, 2.0, 0.5]
    losses = [s["loss_mm2"] for s in starts]
    assert all(np.isfinite(losses))
    assert [s["chosen"] for s in starts] == [x == min(losses) for x in losses]
    assert fit.steps <= TINY.max_steps
    # the fit went on from the chosen start: its final loss is at most that start's loss after screening
    assert float(np.sum(fit.residuals ** 2)) <= min(losses) * (1 + 1e-4)
    one, _ = fit_plant(a, p, period_s=0.3, model="memory", config=TINY)
    assert one.starts == ()


@pytest.mark.parametrize("field, value, needle", [
    ("start_valve_scales", (1.0, -2.0), "start_valve_scales must be positive factors"),
    ("screen_steps", 4, "screen_steps must lie in 1 .. max_steps - 1 (3), got 4"),
])
def test_bad_start_settings_are_named_before_any_work(field, value, needle):
    a, p = np.zeros((160, 2)), np.zeros((161, 2))
    config = dataclasses.replace(TINY, **{"start_valve_scales": (1.0, 2.0), field: value})
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        fit_plant(a, p, period_s=0.3, model="memory", config=config)
