"""The line model, the default plant (docs/concepts/model.md, "The line model"): the valve set-point through the
pneumatic line's first-order lag, a third Maxwell branch, the alias "default", robot files, variants, and a
memory fingerprint that answers over seconds where the memory model answers within a period."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsoft
from jaxsoft import FourChamberRobot
from jaxsoft._errors import ParameterError
from jaxsoft.plants._memory_figures import quiet
from jaxsoft.plants._pneumatic import DEFAULT_MODEL, LINE_FIELDS, MODELS, resolve_model
from jaxsoft.plants._viscoelastic import branch_stiffness, line_branch_stiffness


def test_the_default_plant_is_the_line_model_and_default_names_it():
    assert DEFAULT_MODEL == "line" and MODELS == ("line", "memory", "quasi_static")
    assert FourChamberRobot().model == "line" == FourChamberRobot(model="default").model
    assert resolve_model("memory") == "memory" and resolve_model("default") == "line"
    with pytest.raises(ParameterError, match="or 'default'"):
        FourChamberRobot(model="fast")


def test_state_has_a_line_per_chamber_and_three_branches():
    p = jaxsoft.named_robot("alpha0")
    s = FourChamberRobot().init(p)
    assert s.line.shape == (4,) and s.branch.shape == (3, 2)
    assert FourChamberRobot(model="memory").init(p).branch.shape == (2, 2)
    arm = FourChamberRobot(layout=jaxsoft.ChamberLayout.evenly(3)).init(jaxsoft.nominal_robot(3))
    assert arm.line.shape == (3,)


@pytest.mark.slow  # about 15 s: long rollouts of the line model
def test_the_line_lags_the_set_point_as_a_first_order_stage():
    """From rest, a held command u after the transport delay d: u_l(T) = u (1 - exp(-(T - d) / tau_l))."""
    plant = FourChamberRobot(period_s=0.3)
    p = quiet(jaxsoft.named_robot("alpha0"))
    step = jax.jit(lambda s, a: plant.step(p, s, a, jax.random.PRNGKey(0)))
    s, _ = step(plant.init(p), jnp.array([1.0, 0.0]))  # chamber at 180 deg, 0.5 bar
    tau, d = float(p.line_tau_s), float(p.delay_s)
    want = 0.5 * (1.0 - np.exp(-(0.3 - d) / tau))
    np.testing.assert_allclose(np.asarray(s.line), [0.0, 0.0, want, 0.0], atol=2e-6)
    assert float(s.pressure[2]) < want  # the orifice stage follows the line, behind it
    s2, _ = step(s, jnp.array([1.0, 0.0]))
    want2 = 0.5 + (want - 0.5) * np.exp(-0.3 / tau)
    assert float(s2.line[2]) == pytest.approx(want2, abs=2e-6)


def test_third_branch_adds_to_the_silicone_branches():
    k = line_branch_stiffness(jnp.asarray(0.01), jnp.asarray(0.85), jnp.asarray(0.5), jnp.asarray(0.4))
    two = branch_stiffness(jnp.asarray(0.01), jnp.asarray(0.85), jnp.asarray(0.5))
    np.testing.assert_allclose(np.asarray(k[:2]), np.asarray(two), rtol=1e-6)
    assert float(k[2]) == pytest.approx(0.004, rel=1e-6)


@pytest.mark.slow  # about 20 s: step responses of two plant models
def test_the_line_model_answers_later_than_the_memory_model():
    """Step from rest: the memory model has most of its travel at 0.3 s, the line model little of it; both get
    there within seconds (the line model's creep keeps going)."""
    p = quiet(jaxsoft.named_robot("alpha0"))
    travel = {}
    for model in ("line", "memory"):
        plant = FourChamberRobot(period_s=0.3, model=model)
        run = jax.jit(lambda a, plant=plant: jaxsoft.rollout(plant, p, a, jax.random.PRNGKey(0)))
        x = np.asarray(run(jnp.tile(jnp.array([[1.0, 0.0]]), (20, 1))))[:, 0]
        travel[model] = x[0] / x[-1], x[-1]
    assert travel["memory"][0] > 0.6 and travel["line"][0] < 0.3
    assert travel["line"][1] == pytest.approx(travel["memory"][1], rel=0.25)  # same robot, same reach


def test_a_memory_robot_file_may_leave_the_line_fields_out(tmp_path):
    p = jaxsoft.named_robot("alpha0")
    path = tmp_path / "old.json"
    jaxsoft.save_robot(path, p, model="memory")
    doc = json.loads(path.read_text())
    for field in LINE_FIELDS:
        del doc["params"][field]
    path.write_text(json.dumps(doc))
    back = jaxsoft.load_robot(path)
    assert back.model == "memory" and float(back.params.line_tau_s) == pytest.approx(0.8)
    doc["model"] = "line"
    path.write_text(json.dumps(doc))
    with pytest.raises(ParameterError, match="'line_tau_s' is missing"):
        jaxsoft.load_robot(path)


def test_variants_vary_the_line_parameters_and_keep_the_rest():
    pop = jaxsoft.sample_variants(jax.random.PRNGKey(3), 64)
    for field in LINE_FIELDS:
        v = np.asarray(getattr(pop, field))
        assert v.shape == (64,) and np.all(v > 0) and 0.2 < np.std(np.log(v)) < 0.5
    betas = jaxsoft.named_robots(("beta1", "beta2", "beta3"))
    np.testing.assert_allclose(np.asarray(betas.relaxed_ratio), [0.904, 0.836, 0.843], atol=6e-4)  # as before


def test_bad_line_parameters_get_specific_errors():
    p = jaxsoft.named_robot("alpha0")
    with pytest.raises(ParameterError, match="line_tau_s"):
        FourChamberRobot().init(p._replace(line_tau_s=jnp.asarray(0.0)))
    with pytest.raises(ParameterError, match="prony3_ratio"):
        FourChamberRobot().init(p._replace(prony3_ratio=jnp.asarray(-0.1)))


@pytest.mark.slow  # about 40 s alone, 90 s beside another worker: reverse mode through the diffrax solve compiles
def test_gradients_through_the_line_model_match_finite_differences():
    """jax.grad of a 12-period rollout's loss w.r.t. a scale of the actions, against central differences."""
    p = jaxsoft.named_robot("beta1")
    acts = jaxsoft.random_smooth_actions(jax.random.PRNGKey(2), 12, 2)
    plant = FourChamberRobot(period_s=0.3)

    def loss(scale):
        obs = jaxsoft.rollout(plant, p, acts * scale, jax.random.PRNGKey(0))
        return jnp.mean(jnp.sum((obs - 5.0) ** 2, -1))

    vg = jax.jit(jax.value_and_grad(loss))
    g = float(vg(1.0)[1])
    h = 3e-3
    fd = (float(vg(1.0 + h)[0]) - float(vg(1.0 - h)[0])) / (2 * h)
    assert abs(g) > 1.0 and g == pytest.approx(fd, rel=2e-3)


def test_memory_strength_scales_the_third_branch_too():
    p = jaxsoft.named_robot("alpha0")
    off, twice = jaxsoft.scale_memory(p, 0.0), jaxsoft.scale_memory(p, 2.0)
    assert float(off.prony3_ratio) == 0.0 and float(twice.prony3_ratio) == pytest.approx(0.8)
    assert float(off.line_tau_s) == float(p.line_tau_s)  # the line's lag is pneumatics, not memory
