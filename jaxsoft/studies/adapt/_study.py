"""The whole study as one JSON-ready dict, its figure, and its entries for results.json and the report."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..._errors import ConfigError
from ._config import AdaptConfig, _setup
from ._evaluate import _evaluate, _goals, _per_robot, _summary, w_trace
from ._finetune import _finetune
from ._gradients import _gradients


def _null_progress(label):
    return lambda *a: None


def run_adapt_study(config: AdaptConfig, lstm_cfg, lstm_params, *, parts=("eval", "gradient", "finetune"),
                    progress: Callable[[str], Callable] | None = None,
                    on_part: Callable[[dict], None] | None = None) -> dict:
    """The whole study (see the module docstring); a JSON-ready dict.

    Args:
        config: sizes and seeds.
        lstm_cfg, lstm_params: the supervised LSTM (e.g. from :func:`jaxsoft.load_checkpoint`).
        parts: which of ``"eval"`` (always run), ``"gradient"``, ``"finetune"``.
        progress: ``progress(label) -> callback`` for progress bars (stderr); called per stage.
        on_part: called with the result so far after each part (e.g. to write it to disk).
    """
    on_part = on_part or (lambda out: None)
    if config.variants < 1:
        raise ConfigError(f"adapt config field 'variants' must be >= 1, got {config.variants}")
    progress = progress or _null_progress
    hyper = dict(config.hyper)
    t0 = time.time()
    s = _setup(config, lstm_cfg, lstm_params)
    ev = _evaluate(s, config, lstm_params, hyper, progress)
    variant_mask = np.asarray(s.groups) == "variant"
    pop = _summary(s, config, ev, variant_mask)
    per_robot = _per_robot(s, config, ev)
    out = {
        "plant": config.plant,
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(config).items()
                   if not k.startswith("arm_")},
        "lstm": lstm_cfg.label if hasattr(lstm_cfg, "label") else str(lstm_cfg),
        "hyper": hyper,
        **pop,
        "per_robot": per_robot,
    }
    out["goals"] = _goals(pop, per_robot)
    first = int(np.nonzero(np.asarray(s.names) == "alpha0")[0][0]) if "alpha0" in s.names else 0
    rob0 = jax.tree_util.tree_map(lambda x: jnp.asarray(x[first]), s.robots)
    out["w_trace"] = {"robot": s.names[first], "trajectory": config.trajectories[-1],
                      **w_trace(s, hyper, rob0, s.targets[-1], jnp.asarray(ev["keys"][first, -1, 0]))}
    on_part(out)
    if "gradient" in parts:
        out["gradient_w"] = _gradients(s, config, ev, progress)
        on_part(out)
    if "finetune" in parts:
        out["finetuned_lstm"] = _finetune(s, config, ev, hyper, progress)
    out["wall_s"] = round(time.time() - t0, 1)
    return out


def plot_w_trace(result: dict, path) -> str:
    """Figure of ``w_t`` over the traced run (top) next to its step error (bottom); writes a PNG, returns its path."""
    from ..._plots import _plt

    plt = _plt()
    tr = result["w_trace"]
    fig, (ax_w, ax_e) = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    t = np.arange(1, len(tr["w"]) + 1)
    ax_w.plot(t, tr["w"], color="tab:green", lw=1.2, label="adaptive $w_t$")
    ax_w.axhline(0.1, color="gray", ls="--", lw=0.8, label="paper $w = 0.1$")
    ax_w.set_ylim(-0.03, 1.03)
    ax_w.set_ylabel("$w_t$")
    ax_w.legend(loc="lower right", fontsize=8)
    ax_e.plot(t, tr["error_pct"], color="tab:blue", lw=1.0)
    ax_e.set_ylabel("error (% of workspace)")
    ax_e.set_xlabel("control step")
    fig.suptitle(f"adaptive hybrid on {tr['robot']}, trajectory {tr['trajectory']} ({result.get('plant', '')})",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def beyond_summary(result: dict) -> dict:
    """The compact entry for ``results.json["beyond"]["adaptive"]``: the headline figures of a study result."""
    pick = lambda d, *keys: {k: d[k] for k in keys if k in d}
    out = {
        "plant": result["plant"],
        "population": {"variants": result["config"]["variants"], "variant_seed": result["config"]["variant_seed"],
                       "robots_finite": result.get("robots"), "robots_nonfinite": result.get("robots_nonfinite"),
                       "trajectories": result["config"]["trajectories"], "trials": result["config"]["trials"]},
        "lstm": pick(result["lstm"], "mean", "std"),
        "w0.1": pick(result["w0.1"], "mean", "std"),
        "best_fixed": pick(result["best_fixed"], "w", "mean", "std"),
        "oracle": pick(result["oracle"], "mean"),
        "adaptive": pick(result["adaptive"], "mean", "std"),
        "hyper": result["hyper"],
        "goals": result["goals"],
        "per_robot": {n: {c: round(v[c]["mean"], 3) for c in ("lstm", "w0.1", "adaptive", "best_fixed")}
                      for n, v in result["per_robot"].items()},
    }
    if "gradient_w" in result:
        g = result["gradient_w"]
        out["gradient_w"] = {"check": g["check"]["scalar"], "population": g["population"]}
    if "finetuned_lstm" in result:
        out["finetuned_lstm"] = {k: v for k, v in result["finetuned_lstm"].items() if isinstance(v, dict)}
    return out


def goals_text(result: dict) -> str:
    """The study's three goals against its figures, in words (each "met" or "not met" from the numbers): the
    adaptive hybrid at or below the hindsight oracle, below w = 0.1 on every named robot, and on alpha0 within
    5 % of alpha0's best fixed w."""
    g = result["goals"]
    return (f"Adaptive / oracle = {g['adaptive_over_oracle']:.3f} (goal <= 1: {'met' if g['adaptive_le_oracle'] else 'not met'}); "
            f"below w = 0.1 on every named robot: {'yes' if g['adaptive_lt_w0.1_every_named'] else 'no'}; "
            + (f"alpha0 adaptive / best fixed = {g['alpha0_ratio_to_best_fixed']:.3f} (goal <= 1.05: "
               f"{'met' if g['alpha0_within_5pct_of_best_fixed'] else 'not met'})." if "alpha0_ratio_to_best_fixed" in g
               else ""))


def beyond_markdown(result: dict, figure: str | None = "adapt_w.png") -> list[str]:
    """Lines of the report's "Beyond the paper" section from a study result (every figure from the dict)."""
    f = lambda d: f"{d['mean']:.2f} +- {d['std']:.2f}" if "std" in d else f"{d['mean']:.2f}"
    c = result["config"]
    lines = [
        "## Beyond the paper: an online weight",
        "",
        f"Adaptive hybrid (Kalman-gain-style `w_t`, docs/concepts/adaptive.md; hyper-parameters {result['hyper']} chosen on "
        f"alpha0 only) on {c['variants']} beta-like variants (seed {c['variant_seed']}), trajectories "
        f"{', '.join(c['trajectories'])}, {c['trials']} trial(s), plant `{result['plant']}`; error in % of the working space.",
        "",
        "| controller | variants |",
        "| --- | --- |",
        f"| LSTM alone | {f(result['lstm'])} |",
        f"| hybrid, w = 0.1 (paper) | {f(result['w0.1'])} |",
        f"| best fixed w = {result['best_fixed']['w']:g} | {f(result['best_fixed'])} |",
        f"| hindsight oracle (best grid w per robot and trajectory) | {f(result['oracle'])} |",
        f"| adaptive | {f(result['adaptive'])} |",
        "",
        *([f"{result['robots_nonfinite']} of the {c['variants']} variants diverged under some controller: counted, "
           f"not averaged (the table is over the other {result['robots']})."] if result.get("robots_nonfinite") else []),
        goals_text(result),
        "",
        "| robot | LSTM | w = 0.1 | its best fixed w | adaptive |",
        "| --- | --- | --- | --- | --- |",
    ]
    for n, v in result["per_robot"].items():
        lines.append(f"| {n} | {v['lstm']['mean']:.2f} | {v['w0.1']['mean']:.2f} | "
                     f"{v['best_fixed']['mean']:.2f} (w = {v['best_fixed']['w']:g}) | {v['adaptive']['mean']:.2f} |")
    if "gradient_w" in result:
        gw = result["gradient_w"]
        pop = gw["population"]
        lines += ["", f"Gradient w.r.t. w ({gw['check']['robot']}, w = {gw['check']['w']}): jax.grad "
                  f"{gw['check']['scalar']['grad']:.4g}, central difference {gw['check']['scalar']['fd']:.4g}."]
        if pop:
            lines.append(f"Population descent ({pop['variants']} variants): w = {pop['gd']['w']:.3f}, error "
                         f"{pop['gd']['mean']:.2f}; grid optimum w = {pop['grid']['w']:g}, error {pop['grid']['mean']:.2f}.")
    if "finetuned_lstm" in result:
        ft = result["finetuned_lstm"]
        lines += ["", "| LSTM fine-tuned through the population | LSTM before | after | adaptive before | after |",
                  "| --- | --- | --- | --- | --- |"]
        for k, v in ft.items():
            if isinstance(v, dict):
                lines.append(f"| {k} ({v['n_robots']} robots) | {f(v['lstm']['before'])} | {f(v['lstm']['after'])} | "
                             f"{f(v['adaptive']['before'])} | {f(v['adaptive']['after'])} |")
    if figure:
        lines += ["", f"![w_t over a run next to its error]({figure})"]
    return lines + [""]
