"""``results.json`` and ``report.md`` of ``jaxsoft reproduce``."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import sys
from pathlib import Path

import numpy as np

from ._config import BETA3_W, PAPER, ReproduceConfig
from ._discussion import (
    sim_discussion,
    table1_gru_comparison,
    table1_ranking,
    table2_discussion,
    table3_discussion,
    table4_discussion,
)
from ._run import _ms


def _results_json(stages: dict, timing: dict, config: ReproduceConfig, *, by_model: dict | None = None) -> dict:
    """``results.json`` of the main model's ``stages``; ``by_model`` (every model's stages) joins the models'
    ``controllers`` stages in ``beyond.controllers``."""
    def table(name):
        return stages.get(name, {}).get("table", {})

    sim = stages.get("sim_study", {})
    sim_out = {k: _ms(sim[k]) for k in ("Hybrid", "CC") if isinstance(sim.get(k), dict)}
    fig5b = stages.get("fig5b", {})
    return {
        "table1": table("table1"),
        "table2": table("table2"),
        "table3": table("table3"),
        "table4": table("table4"),
        "sim_study": sim_out if sim_out else {"available": False},
        "elastica_study": _elastica_json(stages.get("elastica_study", {})),
        "fig5b": {k: fig5b.get(k) for k in ("alpha_vs_alpha0_mm", "beta_vs_alpha0_mm")},
        "timing_s": timing,
        "config": dataclasses.asdict(config),
        "units": "percent of the working space (fig5b: mm)",
        "beyond": _beyond_json(stages, by_model),
    }


def _elastica_json(stage: dict) -> dict:
    """The rod study's headline figures and the PRB fidelity summary (the full figures in the stage cache
    and ``OUT/elastica_study/``)."""
    if not stage.get("available"):
        return {"available": False, "reason": stage.get("reason", "stage not run")}
    study, fid = stage["study"], stage["fidelity"]
    return {"available": True,
            **{c: _ms(study[c]) for c in ("Hybrid", "CC", "Adaptive") if isinstance(study.get(c), dict)},
            "paper": study["paper"], "per_arm": study["per_arm"],
            "fidelity": {"summary": fid["summary"], "fitted_damping_rate": fid["fitted_damping_rate"],
                         "per_arm": fid["per_arm"]}}


def _controllers_of(stages: dict, by_model: dict | None) -> dict | None:
    """The ``controllers`` stage of every plant model joined into one study result (plant models in run
    order, the main one first), or the main model's stage record when it did not run (``available`` False).
    A model whose stage did not run is left out and named under ``not_run``."""
    from .._controllers_study import combine_controllers_results

    main = stages.get("controllers")
    if not main or not main.get("available") or not by_model:
        return main
    runs, missing = [], {}
    for model, st in by_model.items():
        ctrl = st.get("controllers")
        if ctrl and ctrl.get("available") and "plants" in ctrl:
            runs.append({k: v for k, v in ctrl.items() if k != "available"})
        else:
            missing[model] = (ctrl or {}).get("reason") or ("cached in a layout without per-model results: rerun "
                                                             "the stage with --force" if ctrl else "its stage did not run")
    if not runs:
        return {"available": False, "reason": "; ".join(f"{m}: {r}" for m, r in missing.items())}
    out = {"available": True, **combine_controllers_results(runs)}
    if missing:
        out["not_run"] = missing
    return out


def _beyond_json(stages: dict, by_model: dict | None = None) -> dict:
    from ..adapt import beyond_summary

    out = {}
    ctrl = _controllers_of(stages, by_model)
    if ctrl:
        out["controllers"] = ({k: v for k, v in ctrl.items() if k != "available"} if ctrl.get("available")
                              else {"available": False, "reason": ctrl.get("reason")})
    ad = stages.get("adapt")
    if ad:
        out["adaptive"] = beyond_summary(ad) if ad.get("available") else {"available": False,
                                                                          "reason": ad.get("reason")}
    ic = stages.get("interchange")
    if ic:
        out["interchange"] = ({"config": ic["raw"]["config"], "plant": ic["raw"]["plant"], **ic["summary"]}
                              if ic.get("available") else {"available": False, "reason": ic.get("reason")})
    return out


def _pm(d) -> str:
    if d is None:
        return "-"
    if isinstance(d, dict):
        m, s = d.get("mean"), d.get("std")
    else:
        m, s = d
    if m is None:
        return "-"
    if s is None or (isinstance(s, float) and math.isnan(s)):
        return f"{m:.2f}"
    return f"{m:.1f} +- {s:.1f}"


def _pct(d) -> str:
    return "-" if not isinstance(d, dict) or d.get("mean") is None else f"{d['mean']:.2f}"


def _report(stages: dict, timing: dict, config: ReproduceConfig, out: Path, *, by_model: dict | None = None,
            model: str | None = None) -> str:
    """``report.md``: every section whose stage ran, in the paper's order, for one plant model (``model``,
    default the main one); with ``by_model`` (every model's stages) a side-by-side section comes first."""
    model = model or config.plant_models[0]
    L: list[str] = []
    L += _section_intro(stages, config)
    L += [f"Plant model of the detailed sections below: **{model}** ({_MODEL_TEXT.get(model, model)}).", ""]
    if by_model and len(by_model) > 1:
        L += _section_side_by_side(by_model, config)
    L += _section_training(stages, config)
    L += _section_fig5b(stages)
    L += _section_table1(stages, config)
    L += _section_table2(stages)
    L += _section_table3(stages, config, model)
    L += _section_table4(stages)
    L += _section_sim(stages)
    L += _section_elastica(stages)
    L += _section_beyond(stages, by_model)
    L += _section_timing(timing)
    return "\n".join(L)


_MODEL_TEXT = {
    "line": ("the default plant: the memory model with the pneumatic line's lag and a third relaxation branch, "
             "its memory fingerprint in the range of real robots; docs/concepts/model.md"),
    "memory": "viscoelastic creep, friction hysteresis and orifice-flow pneumatics; docs/concepts/model.md",
    "quasi_static": "the memory-free plant with first-order chamber lags of the first landing",
}


def _cell(stats) -> str:
    return _pm(stats) if isinstance(stats, dict) else "-"


def _table_node(columns: list[str], rows: list[list[str]]) -> dict:
    return {"columns": columns, "rows": rows}


def _side_rows(rows: list[str], models: list[str], get, paper: dict, trajs=("A", "B")) -> dict:
    columns = ["row"] + [f"{t} ({m})" for t in trajs for m in models + ["paper"]]
    out = []
    for r in rows:
        cells = [r]
        for t in trajs:
            cells += [_cell(get(m, r, t)) for m in models]
            p = paper.get(r, {})
            cells.append(_pm(p.get(t)) if isinstance(p, dict) else "-")
        out.append(cells)
    return _table_node(columns, out)


def side_by_side(by_model: dict, models: list[str]) -> dict:
    """Tables 1-4 and Fig. 5B with a column per plant model and the paper's beside them, and each model's
    comparison sentences (computed from its figures): ``{"models", "tables": {name: {"columns", "rows"}},
    "sentences": {"table3" | "table4": {model: text}}}``, the data of the report's side-by-side section and
    of ``results.json``'s ``side_by_side``. A table some model lacks is left out."""
    from ._discussion import hybrid_effect, rate_effect, switch_trend

    models = [m for m in models if m in by_model]
    tables: dict[str, dict] = {}
    sentences: dict[str, dict] = {}
    if not models:
        return {"models": models, "tables": tables, "sentences": sentences}
    first = by_model[models[0]]
    t2 = lambda m, r, t: by_model[m].get("table2", {}).get("details", {}).get(r, {}).get(t)  # noqa: E731
    rows2 = list(first.get("table2", {}).get("details", {}))
    if rows2:
        tables["table2"] = _side_rows(rows2, models, t2, PAPER["table2"])
        sentences["table2"] = {m: hybrid_effect(by_model[m]["table2"]["details"]) for m in models
                               if by_model[m].get("table2")}
    t3 = lambda m, r, t: by_model[m].get("table3", {}).get("details", {}).get(r, {}).get(t)  # noqa: E731
    rows3 = list(first.get("table3", {}).get("details", {}))
    if rows3:
        tables["table3"] = _side_rows(rows3, models, t3, PAPER["table3"])
        sentences["table3"] = {m: rate_effect(by_model[m]["table2"]["details"], by_model[m]["table3"]["details"])
                               for m in models if by_model[m].get("table2") and by_model[m].get("table3")}
    if all(by_model[m].get("table4") for m in models):
        tables["table4"] = _table_node(
            ["switch step"] + models + ["paper"],
            [[k] + [_pm(by_model[m]["table4"]["details"].get(k)) for m in models] + [_pm(PAPER["table4"][k])]
             for k in first["table4"]["details"]])
        sentences["table4"] = {m: switch_trend(by_model[m]["table4"]) for m in models}
    if all(by_model[m].get("fig5b") for m in models):
        tables["fig5b"] = _table_node(
            ["figure"] + models + ["paper"],
            [[label] + [f"{by_model[m]['fig5b'][key]:.2f}" for m in models] + [f"{PAPER['fig5b'][key]}"]
             for key, label in (("alpha_vs_alpha0_mm", "alpha0 vs alpha*"), ("beta_vs_alpha0_mm", "alpha0 vs beta*"))])
    if all(by_model[m].get("table1") for m in models):
        tables["table1"] = _table_node(
            ["configuration"] + models + ["paper"],
            [[lab] + [f"{by_model[m]['table1']['table'][lab]['mean']:.2f}" for m in models]
             + [f"{PAPER['table1'].get(lab, '-')}"] for lab in first["table1"]["table"]])
    return {"models": models, "tables": tables, "sentences": sentences}


def _markdown_table(node: dict) -> list[str]:
    return (["| " + " | ".join(node["columns"]) + " |", "| --- |" + " --- |" * (len(node["columns"]) - 1)]
            + ["| " + " | ".join(r) + " |" for r in node["rows"]])


_SIDE_TITLES = {"table2": "Table 2 (error %)", "table3": "Table 3 (hybrid, error %)",
                "table4": "Table 4 (alpha1, B, kinematics only from the switch step; error %)",
                "fig5b": "Fig. 5B (mm)", "table1": "Table 1 (LSTM test error %)"}


def _section_side_by_side(by_model: dict, c: ReproduceConfig) -> list[str]:
    """Tables 1-4 and Fig. 5B with a column per plant model, the paper's beside them, and what each
    model's figures say (computed, per model): :func:`side_by_side` as markdown."""
    data = side_by_side(by_model, list(c.plant_models))
    models = data["models"]
    L = ["## Both plant models side by side", "",
         "The same protocol on each plant model (" + "; ".join(f"**{m}**: {_MODEL_TEXT.get(m, m)}" for m in models)
         + "). Each model's full report: `report.md` (" + models[0] + ") and `"
         + "`, `".join(f"{m}/report.md" for m in models[1:]) + "`.", ""]
    for name in ("table2", "table3", "table4", "fig5b", "table1"):
        if name not in data["tables"]:
            continue
        L += [f"### {_SIDE_TITLES[name]}", ""] + _markdown_table(data["tables"][name]) + [""]
        said = data["sentences"].get(name, {})
        if said:
            L += [f"- {m}: {text}" for m, text in said.items()] + [""]
    return L


def _section_intro(stages: dict, c: ReproduceConfig) -> list[str]:
    from ...loop._metrics import ARM_ERROR_DEFINITION, ERROR_DEFINITION
    from ...plants._trajectories import CIRCLE_RADIUS_MM, CURVE_AMPLITUDE_MM, SQUARE_HALF_SIDE_MM, TRIANGLE_RADIUS_MM

    L = ["# jaxsoft reproduce: the paper's experiments on the simulated robots", ""]
    if c.quick:
        L += ["**QUICK RUN (`--quick`)**: a reduced smoke version, *not* the reproduction: "
              f"{c.n_samples} samples instead of 20000, LSTM {c.lstm} instead of 4-10-128-0.1 "
              f"({c.max_epochs} epochs), Table 1 on scaled-down configurations ({', '.join(c.table1_configs)}, "
              f"{c.table1_max_epochs} epoch), {c.trials} trial(s) per robot instead of 3, "
              f"Fig. 5B on {c.calib_workspace_samples} / {c.calib_compare_steps} samples. "
              "The numbers only show that every stage runs.", ""]
    L += ["All results are from simulated robots (`jaxsoft.named_robot`), never tuned to a controller result. "
          "The paper's figures are from the physical rig.", ""]
    L += ["## Definitions", "",
          f"- Tracking error (Tables 2-4): {ERROR_DEFINITION}. The target of tick t is the desired p_(t+1); "
          "the error of tick t is measured at the end of that control period (tracker noise included).",
          f"- Simulation study: {ARM_ERROR_DEFINITION}.",
          f"- Table 1: {stages.get('table1', {}).get('definition', '-')}. The paper does not define its "
          "Table 1 figure; the columns compare in ranking, not necessarily in value (no std: one test split).",
          f"- Trajectory A: a circle of radius {CIRCLE_RADIUS_MM:g} mm then a square of half-side "
          f"{SQUARE_HALF_SIDE_MM:g} mm, both centred on the rest position; B: an equilateral triangle of "
          f"circumradius {TRIANGLE_RADIUS_MM:g} mm then a wave x = -R cos(pi s), y = {CURVE_AMPLITUDE_MM:g} sin(2 pi s) "
          f"(R = {TRIANGLE_RADIUS_MM:g} mm); targets equally spaced in arc length ({c.n_targets} by default). "
          "See `trajectories.png`.",
          "- LSTM rows: the hybrid with w = 0 (its action equals the LSTM's exactly). Hybrid: w = 0.1, "
          f"beta3 w = {BETA3_W:g} as in the paper (`beta*-Hybrid`); `beta*-Hybrid (w=0.1)` keeps 0.1 on beta3 too. "
          "Kinematics controller: the paper-faithful iterative solver (5 Adam steps, lr 0.02, for K and for "
          "the action, warm-started), positions normalised by the working-space half side.",
          "- Trials differ in the plant's noise (actuation pressure noise and tracker noise); a robot's trial "
          "k gets the same noise keys under every controller.", ""]
    L += ["## Configuration", "", "```json", json.dumps(dataclasses.asdict(c), indent=1), "```", "",
          f"Seed {c.seed} (data collection key PRNGKey(seed); LSTM initialisation, shuffling and dropout from "
          "the same seed; closed-loop noise keys folded from it per robot, trial and trajectory).", ""]
    return L


def _section_training(stages: dict, c: ReproduceConfig) -> list[str]:
    tr = stages.get("train", {})
    if not tr:
        return []
    L = ["## LSTM training", "",
         f"{tr.get('label')} on {tr.get('n_samples')} samples (split {tr.get('split_sizes')}), best epoch "
         f"{tr.get('best_epoch')} of {tr.get('epochs_run')} (max {c.max_epochs}, "
         f"{'stopped early' if tr.get('stopped_early') else 'epoch budget reached'}), test error "
         f"{tr.get('test_error_pct', float('nan')):.2f} %, training wall time {tr.get('train_time_s', 0):.0f} s.", ""]
    if not tr.get("stopped_early") and not c.quick:
        per_epoch = tr.get("train_time_s", 0) / max(tr.get("epochs_run", 1), 1)
        L += [f"The epoch budget ({c.max_epochs}) is set by the 15-minute limit of the full run on a 2-core CPU "
              f"({per_epoch:.0f} s per epoch in this run); the paper trained to early stopping "
              "(patience 5) on a GPU.", ""]
    return L


def _section_fig5b(stages: dict) -> list[str]:
    from ...plants._robots import WORKSPACE_MM

    fb = stages.get("fig5b", {})
    if not fb:
        return []
    p = PAPER["fig5b"]
    return ["## Fig. 5B: the same actuation sequence on different robots", "",
            "| figure | ours (mm) | paper (mm) |", "| --- | --- | --- |",
            f"| alpha0 vs alpha* | {fb.get('alpha_vs_alpha0_mm', float('nan')):.2f} | {p['alpha_vs_alpha0_mm']} |",
            f"| alpha0 vs beta* | {fb.get('beta_vs_alpha0_mm', float('nan')):.2f} | {p['beta_vs_alpha0_mm']} |",
            f"| working space x / y | {fb['workspace_mm'][0]:.1f} / {fb['workspace_mm'][1]:.1f} | {WORKSPACE_MM} |",
            "", "Per robot: " + ", ".join(f"{k} {v:.2f}" for k, v in fb.get("distance_to_alpha0_mm", {}).items()), ""]


def _section_table1(stages: dict, c: ReproduceConfig) -> list[str]:
    t1 = stages.get("table1", {})
    if not t1:
        return []
    gru = [k for k in t1["table"] if k.startswith("gru-")]
    L = ["## Table 1: LSTM test error" + (" (and the GRU in place of the LSTM)" if gru else ""), "",
         f"Trained on the first {t1.get('n_samples')} samples, at most {c.table1_max_epochs} epoch(s) each "
         f"(the epoch budget is what the full run's time limit allows for {len(t1['table'])} models on a 2-core CPU)."
         + (f" Row {t1['timing']['reused']['config']} is the main LSTM's training stopped at that budget: "
            f"{t1['timing']['reused']['from']}." if t1.get("timing", {}).get("reused") else "")
         + (" The paper has no GRU rows; the ranking below compares the configurations the paper has."
            if gru else ""), "",
         "| layers-window-hidden-dropout | ours (%) | paper (%) | best epoch / epochs |", "| --- | --- | --- | --- |"]
    for label, v in t1["table"].items():
        d = t1["details"][label]
        L.append(f"| {label} | {v['mean']:.2f} +- {v['std']:.2f} | {PAPER['table1'].get(label, '-')} | "
                 f"{d['best_epoch']} / {d['epochs_run']} |")
    L += ["", table1_ranking(t1["table"], t1["details"])]
    if gru:
        L += ["", table1_gru_comparison(t1["table"])]
    return L + [""]


def _rows(details: dict, paper: dict) -> list[str]:
    out = []
    for k, v in details.items():
        p = paper.get(k, {})
        out.append(f"| {k} | {_pm(v['A'])} | {_pm(p.get('A'))} | {_pm(v['B'])} | {_pm(p.get('B'))} |")
    return out


def _alpha0_noise() -> str:
    from ...plants._robots import named_robot

    a0 = named_robot("alpha0")
    act = float(np.asarray(a0.actuation_noise_bar))
    sensor = float(np.asarray(a0.sensor_noise_mm)) * np.sqrt(3.0)
    return f"{act:g} bar actuation noise and {sensor:.2f} mm RMS tracker noise"


def _section_table2(stages: dict) -> list[str]:
    t2 = stages.get("table2", {})
    if not t2:
        return []
    L = ["## Table 2: trajectory following (error % of the working space, mean +- std)", "",
         "| robot-controller | A (ours) | A (paper) | B (ours) | B (paper) |", "| --- | --- | --- | --- | --- |"]
    L += _rows(t2["details"], PAPER["table2"])
    L += ["", "Per robot (mean +- std over steps and trials):", "", "| robot-controller | A | B |", "| --- | --- | --- |"]
    L += [f"| {k} | {_pm(v['A'])} | {_pm(v['B'])} |" for k, v in t2["per_robot"].items()]
    L += ["", "Paper: beta3's LSTM error over 10 %, its hybrid at w = 0.5 under 6 %; best alpha3, B, 2.8 %.", "",
          "Measurements behind the comparison (mean signed error of the LSTM and of the hybrid, mm, and the "
          "mean change the kinematics blend makes to the LSTM's action):", "",
          "| robot-trajectory | LSTM bias (x, y) mm | hybrid bias (x, y) mm | mean abs action change |",
          "| --- | --- | --- | --- |"]
    for k, v in t2.get("diagnostics", {}).items():
        L.append(f"| {k} | {v['lstm_bias_mm']} | {v['hybrid_bias_mm']} | {v['mean_abs_action_change']:.3f} |")
    L += ["", table2_discussion(t2["details"], t2.get("diagnostics"), noise=_alpha0_noise()), "",
          "Figures: `table2_lstm.png`, `table2_hybrid.png` (light green: alpha0's working space from the "
          "collected data; red: desired; blue: mean real path; light blue: band over trials).", ""]
    return L


def _period_note(model: str) -> str:
    """The plant's own time scales beside the control periods (the quasi-static model's chamber lags; the
    memory model's pressures follow the orifice flow instead, its rise time is a calibration figure; the line
    model's set-points pass the line's lag first)."""
    from ...plants._robots import ROBOT_NAMES, named_robot

    if model == "line":
        robots = [named_robot(n) for n in ROBOT_NAMES]
        taus = np.asarray([float(np.asarray(r.line_tau_s)) for r in robots])
        return (f"The line model's set-points reach the valves through the pneumatic line's lag "
                f"({taus.min():.2f}-{taus.max():.2f} s over the named robots) and then fill the chambers through "
                f"the orifice, with creep over 1-10 s: the robots answer over several control periods of "
                f"0.25-0.4 s (alpha0's memory fingerprint: `jaxsoft calibrate --json`).")
    if model != "quasi_static":
        return ("The memory model's chamber pressures follow the valve's orifice flow (rise time 10-90 % of "
                "alpha0: see `jaxsoft calibrate --json`, rise_time_s), with creep over 1-10 s.")
    robots = [named_robot(n) for n in ROBOT_NAMES]
    if not all(hasattr(r, "chamber_tau_s") for r in robots):
        return ""
    taus = np.concatenate([np.asarray(r.chamber_tau_s).ravel() for r in robots])
    delays = np.asarray([float(np.asarray(r.delay_s)) for r in robots])
    return (f"The robots' chamber pressure time constants span {taus.min():.3f}-{taus.max():.3f} s and their "
            f"transport delays {delays.min():.3f}-{delays.max():.3f} s, against control periods of 0.25-0.4 s.")


def _section_table3(stages: dict, c: ReproduceConfig, model: str) -> list[str]:
    from ...plants._trajectories import trajectory

    t2, t3 = stages.get("table2", {}), stages.get("table3", {})
    if not t3:
        return []
    L = ["## Table 3: adaptation (hybrid; error %)", "",
         "| robot-situation | A (ours) | A (paper) | B (ours) | B (paper) |", "| --- | --- | --- | --- | --- |"]
    L += _rows(t3["details"], PAPER["table3"])
    L += ["", "4Hz / 2.5Hz: control period 0.25 s / 0.4 s with the LSTM trained at 0.3 s; 300 / 500 steps: the "
          "same paths discretised into 300 / 500 targets at 0.3 s. Hybrid w = 0.1, beta3 w = 0.5 (as in Table 2). "
          "Figure: `table3.png`.", ""]
    if t2:
        step_mm = {n: float(np.linalg.norm(np.diff(trajectory(n, c.n_targets), axis=0), axis=1).mean()) for n in "AB"}
        L += [table3_discussion(t2["details"], t3["details"], step_mm=step_mm, period_note=_period_note(model)), ""]
    return L


def _section_table4(stages: dict) -> list[str]:
    t4 = stages.get("table4", {})
    if not t4:
        return []
    L = ["## Table 4: kinematics only (w = 1) from the switch step (alpha1, trajectory B)", "",
         "| switch step | ours (%) | paper (%) | ours before / after the switch (mean %) |", "| --- | --- | --- | --- |"]
    for k, v in t4["details"].items():
        ba = t4["before_after_switch_mean_pct"][k]
        L.append(f"| {k} | {_pm(v)} | {_pm(PAPER['table4'][k])} | {ba['before']:.1f} / {ba['after']:.1f} |")
    L += ["", f"Hybrid alone on alpha1, B: ours {_pm(t4['hybrid_alpha1_B'])}, paper {PAPER['table4_hybrid_alpha1']}. "
          "Figure: `table4.png`.", "", table4_discussion(t4), ""]
    return L


def _section_sim(stages: dict) -> list[str]:
    sim = stages.get("sim_study", {})
    L = ["## Simulation study: hybrid vs CC on 25 1-DOF arms", ""]
    if not sim.get("available"):
        return L + [f"Not run: {sim.get('reason', 'stage not run')}.", ""]
    L += ["| controller | ours (%) | paper (%) |", "| --- | --- | --- |"]
    for k in ("Hybrid", "CC"):
        L.append(f"| {k} | {_pm(sim.get(k))} | {_pm(PAPER['sim_study'][k])} |")
    if isinstance(sim.get("LSTM"), dict) and "mean" in sim["LSTM"]:
        L.append(f"| LSTM (offline only) | {_pm(sim['LSTM'])} | - |")
    per_arm = sim.get("per_arm")
    if isinstance(per_arm, list) and per_arm and isinstance(per_arm[0], dict):
        L += ["", "Per arm (mean error %):", "", "| E (kPa) | nu | Hybrid | CC |", "| --- | --- | --- | --- |"]
        for a in per_arm:
            e = a.get("E_pa")
            L.append(f"| {'-' if e is None else f'{e / 1e3:g}'} | {a.get('nu', '-')} | "
                     f"{_pct(a.get('Hybrid'))} | {_pct(a.get('CC'))} |")
    L += ["", sim_discussion(sim)]
    scalars = {k: v for k, v in sim.items() if k not in ("Hybrid", "CC", "LSTM", "available", "per_arm")
               and not isinstance(v, list)}
    if scalars:
        L += ["", "Details:", "", "```json", json.dumps(scalars, indent=1, default=str)[:3000], "```"]
    return L + [""]


def _section_elastica(stages: dict) -> list[str]:
    from .._elastica_report import format_elastica_report

    stage = stages.get("elastica_study", {})
    L = ["## Simulation study on PyElastica rods (the paper's plant)", ""]
    if not stage.get("available"):
        return L + [f"Not run: {stage.get('reason', 'stage not run')}.", ""]
    body = format_elastica_report({"study": stage["study"], "fidelity": stage["fidelity"]}).splitlines()[2:]
    return L + [line.replace("## ", "### ", 1) if line.startswith("## ") else line for line in body] + [""]


def _section_beyond(stages: dict, by_model: dict | None = None) -> list[str]:
    """What this project does beyond the paper: every controller on every robot (one table per plant model
    of ``by_model``), the K fit, the online w."""
    from .._controllers_report import format_controllers_report
    from ..adapt import beyond_markdown

    from ..interchange import interchange_markdown

    L = []
    ctrl, ad, ic = _controllers_of(stages, by_model), stages.get("adapt"), stages.get("interchange")
    if ctrl or ad or ic:
        L += ["# Beyond the paper", ""]
    if ctrl:
        if ctrl.get("available"):
            L += [format_controllers_report(ctrl), ""]
            for model, reason in ctrl.get("not_run", {}).items():
                L += [f"Plant model {model}: no controllers table ({reason}).", ""]
        else:
            L += ["## Every controller on every robot", "", f"Not run: {ctrl.get('reason')}.", ""]
    if ad:
        if ad.get("available"):
            L += beyond_markdown(ad, figure="adapt_w.png") + [""]
        else:
            L += ["## An online weight", "", f"Not run: {ad.get('reason')}.", ""]
    if ic:
        L += ["## Interchangeability over a population", ""]
        if ic.get("available"):
            L += [interchange_markdown(ic["raw"], ic["summary"]),
                  "![ratios](interchange_ratios.png)", "", "![ratio against distance](interchange_distance.png)", ""]
        else:
            L += [f"Not run: {ic.get('reason')}.", ""]
    return L


def _section_timing(timing: dict) -> list[str]:
    L = ["## Wall time per stage", "",
         "CPU time is this process's (all threads); on a shared machine wall time exceeds it by the time other "
         "processes held the cores.", "",
         "| stage | wall time (s) | CPU time (s) | from cache | process |", "| --- | --- | --- | --- | --- |"]
    for name, st in timing.get("stages", {}).items():
        cpu = "-" if st.get("cpu_s") is None else f"{st['cpu_s']:.1f}"
        L.append(f"| {name} | {st['wall_s']:.1f} | {cpu} | {'yes' if st['cached'] else 'no'} | "
                 f"{st.get('lane', 'main')} |")
    total_stages = sum(st["wall_s"] for st in timing.get("stages", {}).values())
    side = [name for name, st in timing.get("stages", {}).items() if st.get("lane") == "side"]
    L += ["", f"Sum of the stage wall times (as computed): {total_stages:.1f} s"
          + (f"; {', '.join(side)} ran in the side process beside the main one (`--jobs 2`), so the sum exceeds "
             "the invocation's wall time. " if side else ". ") +
          f"Wall time of this invocation: {timing.get('total_s', 0):.1f} s on {platform.machine()} "
          f"({os.cpu_count()} CPU cores, 1-minute load average {timing.get('load_average_1min_at_end')} at the "
          f"end), Python {sys.version.split()[0]}. Cached stages show the wall time of the run that computed "
          "them. The `table2` stage includes every closed loop at the training period (Table 3's 300/500-target "
          "runs and Table 4's runs too).", ""]
    not_run = timing.get("not_run") or {}
    if not_run:
        L += ["## Not run in this invocation", "",
              "The studies beyond the paper and the other plant model run where a flag asks:", "",
              "| what | command |", "| --- | --- |"]
        L += [f"| {name} | `{cmd}` |" for name, cmd in not_run.items()]
        L.append("")
    return L
