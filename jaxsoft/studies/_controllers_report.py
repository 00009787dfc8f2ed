"""Markdown of the controllers study (:func:`jaxsoft.studies._controllers_study.run_controllers_study`): one
table per plant model, the K-fit / window study with Table 4's switch runs, the rate study, the cost per
step, and the comparison sentences, each computed from the figures (it says the opposite when they do).
"""

from __future__ import annotations

import numpy as np

__all__ = ["format_controllers_report", "table_comparisons", "model_comparisons"]


def _cell(st: dict | None) -> str:
    return "-" if not st else f"{st['mean']:.2f} +- {st['std']:.2f}"


def _mean_of(row: dict, keys) -> float | None:
    vals = [row[k]["mean"] for k in keys if row.get(k)]
    return float(np.mean(vals)) if len(vals) == len(keys) else None


def table_comparisons(table: dict) -> list[str]:
    """Sentences computed from one plant model's table: the lowest-error row on alpha* and on beta* (mean of
    A and B), and for each hybrid whether it is below its offline network on beta*."""
    rows = table["rows"]
    out = []
    for g in ("alpha0", "alpha*", "beta*"):
        keys = [f"{g} A", f"{g} B"]
        means = {n: m for n, r in rows.items() if (m := _mean_of(r, keys)) is not None}
        if not means:
            continue
        best = min(means, key=means.get)
        worst = max(means, key=means.get)
        out.append(f"On {g} (mean of A and B) the lowest error is {best}'s, {means[best]:.2f} %; the highest is "
                   f"{worst}'s, {means[worst]:.2f} %.")
    keys = ["beta* A", "beta* B"]
    for name, r in rows.items():
        if not name.startswith("Hybrid "):
            continue
        net = name.removeprefix("Hybrid ").rsplit("+", 1)[0]  # "LSTM", "GRU", "streaming LSTM"
        net = net if net in rows else net[:1].upper() + net[1:]
        h, n = _mean_of(r, keys), _mean_of(rows.get(net, {}), keys)
        if h is None or n is None:
            continue
        rel = "below" if h < n else "above" if h > n else "equal to"
        out.append(f"{name} on beta*: {h:.2f} %, {rel} the {net} alone ({n:.2f} %).")
    return out


def model_comparisons(result: dict) -> list[str]:
    """Sentences computed from the tables of two or more plant models: per row, the beta* error (mean of A
    and B) on each model, and which rows change order between the first two models."""
    models = [m for m in result["plant_models"] if "table" in result["plants"].get(m, {})]
    if len(models) < 2:
        return []
    a, b = models[:2]
    ra, rb = result["plants"][a]["table"]["rows"], result["plants"][b]["table"]["rows"]
    keys = ["beta* A", "beta* B"]
    common = [n for n in ra if n in rb and _mean_of(ra[n], keys) is not None and _mean_of(rb[n], keys) is not None]
    if not common:
        return []
    diffs = {n: _mean_of(ra[n], keys) - _mean_of(rb[n], keys) for n in common}
    up = [n for n in common if diffs[n] > 0]
    biggest = max(common, key=lambda n: abs(diffs[n]))
    order_a = sorted(common, key=lambda n: _mean_of(ra[n], keys))
    order_b = sorted(common, key=lambda n: _mean_of(rb[n], keys))
    which = f" ({', '.join(up)})" if 0 < len(up) <= 3 else ""
    out = [(f"On beta* (mean of A and B), {len(up)} of {len(common)} controllers have a higher error on {a} than "
            f"on {b}{which}; the largest change is {biggest}'s, {_mean_of(rb[biggest], keys):.2f} % on {b} to "
            f"{_mean_of(ra[biggest], keys):.2f} % on {a}.")]
    if order_a[0] == order_b[0]:
        out.append(f"{order_a[0]} has the lowest beta* error on both models.")
    else:
        out.append(f"The lowest beta* error is {order_a[0]}'s on {a} and {order_b[0]}'s on {b}.")
    return out


def _format_model(model: str, rec: dict) -> list[str]:
    lines = [f"## Plant model: {model}", "",
             f"alpha0 data: {rec['dataset']['n_samples']} samples, {rec['dataset']['source']}."]
    if rec["networks"]:
        lines += ["", "Offline networks (Table 1 definition, test split):", "",
                  "| network | label | test error % | epochs |", "| --- | --- | --- | --- |"]
    for name, n in rec["networks"].items():
        err = n["test_error_pct"] if n["test_error_pct"] is not None else f"{n['whole_run_error_pct']} (whole run)"
        lines.append(f"| {name} | {n['label']} | {err} | {n['epochs_run']} |")
    if rec.get("cc"):
        lines += ["", f"CC model (identified on alpha0): {rec['cc'].get('summary', rec['cc'])}"]
    if "table" in rec:
        t = rec["table"]
        lines += ["", (f"### The table on {model} (error % of the working space, mean +- std; plant {t['plant']}; "
                       f"hybrid w {t['hybrid_w']})"), "",
                  "| controller | " + " | ".join(t["columns"]) + " |", "| --- |" + " --- |" * len(t["columns"])]
        for name, row in t["rows"].items():
            lines.append(f"| {name} | " + " | ".join(_cell(row.get(col)) for col in t["columns"]) + " |")
        lines += [""] + [" ".join(table_comparisons(t))]
    if "window" in rec:
        w = rec["window"]
        lines += ["", f"### K fit and window (hybrid LSTM+K) on {model}", "",
                  "| fit, pairs | alpha* A | alpha* B | beta* A | beta* B |", "| --- | --- | --- | --- | --- |"]
        for key, row in w["rows"].items():
            lines.append(f"| {key} | " + " | ".join(_cell(row.get(k)) for k in ("alpha* A", "alpha* B", "beta* A", "beta* B")) + " |")
        steps = [k for k in next(iter(w["table4"].values())) if k != "hybrid"]
        lines += ["", f"Table 4 side by side on {model} (alpha1, B; kinematics only from the switch step):", "",
                  "| fit, pairs | hybrid | " + " | ".join(steps) + " |", "| --- | --- |" + " --- |" * len(steps)]
        lines.append("| paper | " + f"{w['paper_table4_hybrid_alpha1']} | "
                     + " | ".join(f"{w['paper_table4'][s][0]} +- {w['paper_table4'][s][1]}" if s in w["paper_table4"] else "-"
                                  for s in steps) + " |")
        for key, t4 in w["table4"].items():
            lines.append(f"| {key} | {_cell(t4['hybrid'])} | " + " | ".join(_cell(t4[s]) for s in steps) + " |")
        lines += ["", "Action jitter from the switch step on (mean |a_t - a_t-1|):", "",
                  "| fit, pairs | hybrid | " + " | ".join(steps) + " |", "| --- | --- |" + " --- |" * len(steps)]
        for key, j in w["action_jitter_after_switch"].items():
            lines.append(f"| {key} | {j['hybrid']} | " + " | ".join(str(j[s]) for s in steps) + " |")
    if "rate" in rec:
        r = rec["rate"]
        rates = list(r["rates"])
        lines += ["", f"### Jacobian vs K at three control rates on {model}", "",
                  "| controller | " + " | ".join(f"{g} {t} {rt}" for rt in rates for g in ("alpha*", "beta*") for t in "AB")
                  + " |", "| --- |" + " --- |" * (4 * len(rates))]
        for name, by_rate in r["rows"].items():
            cells = [_cell(by_rate[rt].get(f"{g} {t}")) for rt in rates for g in ("alpha*", "beta*") for t in "AB"]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines += ["", "| controller | " + " | ".join(f"jitter {rt}" for rt in rates) + " |", "| --- |" + " --- |" * len(rates)]
        for name, by_rate in r["rows"].items():
            lines.append(f"| {name} | " + " | ".join(str(by_rate[rt]["action_jitter"]) for rt in rates) + " |")
    return lines + [""]


def format_controllers_report(result: dict) -> str:
    """Markdown of :func:`run_controllers_study`'s result: one part per plant model, then the models side by
    side and the cost per step."""
    lines = ["# Every controller on every robot", ""]
    cfg = result["config"]
    models = result["plant_models"]
    lines.append(f"Plant models: {', '.join(models)}; on each, networks trained on {cfg['n_samples']} samples of "
                 f"alpha0 at {cfg['period_s']} s, {cfg['trials']} trial(s) per robot and trajectory, "
                 f"{cfg['n_targets']} targets. K fit of every table but the window study: "
                 f"{result['k_fit_of_every_other_table']}.")
    lines.append("")
    for model in models:
        lines += _format_model(model, result["plants"][model])
    side = model_comparisons(result)
    if side:
        lines += [f"## {' vs '.join(models[:2])}", "", " ".join(side), ""]
    if "cost" in result:
        cst = result["cost"]
        lines += [f"## Cost per step ({cst['device']}; {cst['definition']}; batch {cst['batch']})", "",
                  "| controller | 1 robot us/step | x K | batched us/robot-step | x K | host call us | compile s |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for name, v in cst["rows"].items():
            lines.append(f"| {name} | {v['one_robot_us_per_step']} | {v.get('one_robot_vs_K', '-')} | "
                         f"{v['batched_us_per_robot_step']} | {v.get('batched_vs_K', '-')} | {v['host_call_us']} | "
                         f"{v['compile_s']} |")
        lines.append("")
    lines += [f"Wall time {result.get('wall_time_s')} s."]
    return "\n".join(lines) + "\n"
