"""Markdown of the rod study and the PRB fidelity (``jaxsoft elastica-study``, the reproduce report).

Every sentence that compares figures is computed from them (it says the opposite when they do).
"""

from __future__ import annotations

__all__ = ["format_elastica_report", "study_sentences", "fidelity_sentences"]


def _ms(d: dict) -> str:
    return f"{d['mean']:.2f} +- {d['std']:.2f}"


def study_sentences(study: dict) -> list[str]:
    """The comparison sentences of the rod study: hybrid vs CC here, and each against the paper."""
    out = []
    h, c = study.get("Hybrid"), study.get("CC")
    if h and c:
        if h["mean"] < c["mean"]:
            rel = "below"
        elif h["mean"] > c["mean"]:
            rel = "above"
        else:
            rel = "equal to"
        out.append(f"On the rods the hybrid's mean error ({h['mean']:.2f} %) is {rel} the CC controller's "
                   f"({c['mean']:.2f} %); in the paper the hybrid's (2.8 %) is below the CC's (3.0 %), "
                   + ("the same order." if rel == "below" else "the opposite order." if rel == "above"
                      else "where here they tie."))
    for name in ("Hybrid", "CC"):
        if name in study and name in study.get("paper", {}):
            ours, paper = study[name]["mean"], study["paper"][name]["mean"]
            word = "lower than" if ours < paper else "higher than" if ours > paper else "equal to"
            out.append(f"{name}: {ours:.2f} % here, {word} the paper's {paper:.1f} %.")
    a = study.get("Adaptive")
    if a and h:
        word = "below" if a["mean"] < h["mean"] else "above" if a["mean"] > h["mean"] else "equal to"
        out.append(f"The adaptive hybrid ({a['mean']:.2f} %) is {word} the fixed w = 0.1 hybrid ({h['mean']:.2f} %).")
    return out


def fidelity_sentences(fid: dict) -> list[str]:
    """Which joint layout is closer to the rod, and what the fitted damping says."""
    s = fid["summary"]
    out = []
    b, m = s["analytic_base_gain_matched"]["mean"], s["analytic_midpoint_gain_matched"]["mean"]
    closer = "midpoint" if m < b else "base" if b < m else None
    if closer:
        out.append(f"With the static gain matched (the dynamics alone), joints at the segments' {closer}s are closer "
                   f"to the rod: RMS {min(b, m):.2f} % against {max(b, m):.2f} % of 2.4 rad (mean over the rods).")
    b, m = s["analytic_base"]["mean"], s["analytic_midpoint"]["mean"]
    closer = "midpoint" if m < b else "base" if b < m else None
    if closer:
        out.append(f"Unmatched (static stiffness included) the {closer} layout is closer: {min(b, m):.2f} % against "
                   f"{max(b, m):.2f} %.")
    f = s["fitted"]["mean"]
    word = "below" if f < min(b, m) else "not below"
    out.append(f"Fitted to each rod by gradients, the PRB arm's held-out RMS is {f:.2f} %, {word} both analytic maps.")
    d, rate = fid["fitted_damping_rate"], fid["config"]["rod_damping_rate"]
    out.append(f"The fitted PRB damping rate is {d['median']:.2f} 1/s (median; {d['min']:.2f} to {d['max']:.2f}) "
               f"for rods damped at {rate:.2f} 1/s.")
    return out


def format_elastica_report(result: dict) -> str:
    lines = ["# The simulation study on PyElastica rods", ""]
    study = result.get("study")
    if study:
        cfg = study["config"]
        ctrls = [c for c in ("Hybrid", "CC", "Adaptive") if c in study]
        lines += [f"{len(study['per_arm'])} rods ({cfg['plant']}), {cfg['n_trials']} trial(s) each, "
                  f"{cfg['n_steps']} targets; data: {cfg['n_data']} periods on the nominal rod; CC integral gain "
                  f"{cfg['cc']['integral_gain_per_max_torque']:g} x max torque (tuned on the nominal rod).", "",
                  "| controller | error % (mean +- std) | paper |", "| --- | --- | --- |"]
        for c in ctrls:
            paper = study["paper"].get(c)
            lines.append(f"| {c} | {_ms(study[c])} | {_ms(paper) if paper else '-'} |")
        lines += [""] + study_sentences(study) + ["", "Per rod (mean % over trials and steps):", "",
                                                   "| E (kPa) | nu | " + " | ".join(ctrls) + " |",
                                                   "| --- | --- | " + " | ".join("---" for _ in ctrls) + " |"]
        for row in study["per_arm"]:
            lines.append(f"| {row['E_pa'] / 1e3:g} | {row['nu']:g} | "
                         + " | ".join(f"{row[c]['mean']:.2f}" for c in ctrls) + " |")
        lines.append("")
    fid = result.get("fidelity")
    if fid:
        lines += ["## The PRB arm against the rod", "", fid["config"]["definition"] + ".", "",
                  "| E (kPa) | nu | base | midpoint | base, gain matched | midpoint, gain matched | fitted | "
                  "fitted damping (1/s) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in fid["per_arm"]:
            lines.append(f"| {r['E_pa'] / 1e3:g} | {r['nu']:g} | {r['analytic_base']:.2f} | {r['analytic_midpoint']:.2f} | "
                         f"{r['analytic_base_gain_matched']:.2f} | {r['analytic_midpoint_gain_matched']:.2f} | "
                         f"{r['fitted']:.2f} | {r['fitted_damping_rate']:.2f} |")
        s = fid["summary"]
        lines.append("| mean | | " + " | ".join(f"{s[k]['mean']:.2f}" for k in (
            "analytic_base", "analytic_midpoint", "analytic_base_gain_matched", "analytic_midpoint_gain_matched",
            "fitted")) + f" | {fid['fitted_damping_rate']['median']:.2f} (median) |")
        lines += [""] + fidelity_sentences(fid) + [""]
    return "\n".join(lines)
