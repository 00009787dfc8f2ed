"""The report's comparisons, written from the figures they compare.

Every sentence here that states a comparison (lower / higher, oscillates / does not, grows / does not,
like the paper / unlike it) is chosen by the numbers passed in, so the report says the opposite when the
figures do. Each function is pure (figures in, text out) and is tested with made-up figures both ways.
"""

from __future__ import annotations

import numpy as np

from ._config import PAPER

#: Two figures closer than this (percentage points) are reported as "about equal".
SAME_PCT = 0.1


def compare(ours: float, paper: float, *, tol: float = SAME_PCT) -> str:
    """``"below"``, ``"above"`` or ``"about equal to"``: ours against the paper's figure."""
    if abs(ours - paper) <= tol:
        return "about equal to"
    return "below" if ours < paper else "above"


def _lowers(before: float, after: float) -> str:
    if abs(after - before) <= 1e-9:
        return "does not change"
    return "lowers" if after < before else "raises"


def _reduction_pct(before: float, after: float) -> float:
    return 100.0 * (1.0 - after / before) if before > 0 else float("nan")


def table1_ranking(table: dict, details: dict) -> str:
    """Ours against the paper's Table 1 ranking, and what the epoch budget means for it."""
    ours = sorted(table, key=lambda k: table[k]["mean"])
    paper = sorted(PAPER["table1"], key=PAPER["table1"].get)
    common = [k for k in ours if k in PAPER["table1"]]
    same_order = common == [k for k in paper if k in common]
    early = sum(bool(d.get("stopped_early")) for d in details.values())
    text = (f"Ranking, best first: ours {', '.join(ours)}; paper {', '.join(paper)} "
            f"({'the same order' if same_order else 'a different order'} on the configurations both have). "
            f"{early} of {len(table)} configurations stopped early")
    if early < len(table):
        text += ("; the others used the whole epoch budget, so the table compares the configurations at equal "
                 "training effort, where a network that converges faster can come first")
    return text + ". (Ours: +- is the std over test windows.)"


def table1_gru_comparison(table: dict) -> str:
    """The GRU rows of Table 1 against their LSTM rows (same layers-window-hidden-dropout), from the figures;
    empty without GRU rows."""
    pairs = [(k, k.removeprefix("gru-")) for k in table if k.startswith("gru-") and k.removeprefix("gru-") in table]
    if not pairs:
        return ""
    below = [lstm for gru, lstm in pairs if table[gru]["mean"] < table[lstm]["mean"]]
    diffs = [table[gru]["mean"] - table[lstm]["mean"] for gru, lstm in pairs]
    return (f"GRU in place of the LSTM: lower test error in {len(below)} of {len(pairs)} configurations"
            + (f" ({', '.join(below)})" if below else "")
            + f"; GRU minus LSTM from {min(diffs):+.2f} to {max(diffs):+.2f} points.")


def table2_discussion(details: dict, diagnostics: dict | None = None, *, noise: str = "") -> str:
    """Table 2 against the paper: what the hybrid does on alpha* and beta*, the mismatch ratio, and (from
    the bias diagnostics) how much of the LSTM's error is a steady offset and how much the blend removes."""
    d, p = details, PAPER["table2"]
    lines = ["**Comparison with the paper.**"]
    for traj in ("A", "B"):
        a_l, a_h = d["alpha*-LSTM"][traj]["mean"], d["alpha*-Hybrid"][traj]["mean"]
        b_l, b_h = d["beta*-LSTM"][traj]["mean"], d["beta*-Hybrid"][traj]["mean"]
        a0 = d["alpha0-LSTM"][traj]["mean"]
        lines.append(
            f"Trajectory {traj}: alpha0-LSTM {a0:.2f} %, {compare(a0, p['alpha0-LSTM'][traj][0])} the paper's "
            f"{p['alpha0-LSTM'][traj][0]} %; on alpha* the hybrid {_lowers(a_l, a_h)} the LSTM's error "
            f"({a_l:.2f} -> {a_h:.2f} %), on beta* it {_lowers(b_l, b_h)} it ({b_l:.2f} -> {b_h:.2f} %). "
            f"The paper's hybrid lowers it on both (alpha* {p['alpha*-LSTM'][traj][0]} -> "
            f"{p['alpha*-Hybrid'][traj][0]}, beta* {p['beta*-LSTM'][traj][0]} -> {p['beta*-Hybrid'][traj][0]})."
        )
    ratio = d["beta*-LSTM"]["A"]["mean"] / max(d["alpha0-LSTM"]["A"]["mean"], 1e-9)
    paper_ratio = p["beta*-LSTM"]["A"][0] / p["alpha0-LSTM"]["A"][0]
    lines.append(f"The LSTM's error on beta* is {ratio:.1f}x its error on alpha0 (trajectory A; paper: "
                 f"{paper_ratio:.1f}x).")
    red = {g: [_reduction_pct(d[f"{g}-LSTM"][t]["mean"], d[f"{g}-Hybrid"][t]["mean"]) for t in "AB"]
           for g in ("alpha*", "beta*")}
    paper_red = {g: [_reduction_pct(p[f"{g}-LSTM"][t][0], p[f"{g}-Hybrid"][t][0]) for t in "AB"]
                 for g in ("alpha*", "beta*")}
    lines.append(
        "Relative reduction by the hybrid, A / B: " + ", ".join(
            f"{g} {red[g][0]:.0f} / {red[g][1]:.0f} % (paper {paper_red[g][0]:.0f} / {paper_red[g][1]:.0f} %)"
            for g in red) + ".")
    if diagnostics:
        lines.append(_bias_sentence(d, diagnostics))
    if noise and d["alpha0-LSTM"]["A"]["mean"] < p["alpha0-LSTM"]["A"][0]:
        lines.append(f"On alpha0, the LSTM's own training robot, the simulated noise is {noise}.")
    return " ".join(lines)


def _bias_sentence(details: dict, diagnostics: dict) -> str:
    from ...plants._robots import WORKSPACE_MM

    def share(pred) -> float:
        """Mean |LSTM bias| over the mean LSTM error (both mm) of the runs ``pred`` selects."""
        rows = [(k, v) for k, v in diagnostics.items() if pred(k)]
        bias = np.mean([np.linalg.norm(v["lstm_bias_mm"]) for _, v in rows])
        err = np.mean([details[f"{'alpha' if k.startswith('alpha') else 'beta'}*-LSTM"][k[-1]]["mean"]
                       for k, _ in rows]) * WORKSPACE_MM / 100.0
        return float(bias / max(err, 1e-9))

    def left(pred) -> float:
        rows = [v for k, v in diagnostics.items() if pred(k)]
        return float(np.mean([np.linalg.norm(v["hybrid_bias_mm"]) / max(np.linalg.norm(v["lstm_bias_mm"]), 1e-9)
                              for v in rows]))

    not_b3 = lambda k: not k.startswith("beta3")  # noqa: E731
    b3 = lambda k: k.startswith("beta3")  # noqa: E731
    moved = np.mean([v["mean_abs_action_change"] for k, v in diagnostics.items() if not_b3(k)])
    s = share(lambda k: True)
    text = (f"Measured: the LSTM's steady offset (mean signed error) is {100 * s:.0f} % of its mean error on "
            f"alpha* and beta*, so the error is {'mostly' if s >= 0.5 else 'mostly not'} a steady offset. "
            f"With w = 0.1 the blend moves the LSTM's action by {moved:.4f} on average (actions in [-1, 1]) "
            f"and leaves {100 * left(not_b3):.0f} % of the offset")
    if any(b3(k) for k in diagnostics):
        moved3 = np.mean([v["mean_abs_action_change"] for k, v in diagnostics.items() if b3(k)])
        text += f"; with w = 0.5 on beta3 it moves it by {moved3:.3f} and leaves {100 * left(b3):.0f} %"
    return text + "."


def _rate_change(details2: dict, details3: dict) -> tuple[float, float, str]:
    """``(ours, paper, verdict)``: the largest change (points) Table 3's rows make to Table 2's hybrid row,
    ours and the paper's over the same rows, and how ours compares."""
    p2, p3 = PAPER["table2"], PAPER["table3"]
    diffs, paper_diffs = [], []
    for k, v in details3.items():
        base = "alpha*-Hybrid" if k.startswith("alpha") else "beta*-Hybrid"
        for traj in ("A", "B"):
            diffs.append(abs(v[traj]["mean"] - details2[base][traj]["mean"]))
            if k in p3:
                paper_diffs.append(abs(p3[k][traj][0] - p2[base][traj][0]))
    ours, paper = max(diffs), max(paper_diffs) if paper_diffs else float("nan")
    verdict = ("much less than" if ours < 0.5 * paper else "more than" if ours > 1.5 * paper
               else "about as much as")
    return ours, paper, verdict


def table3_discussion(details2: dict, details3: dict, *, step_mm: dict, period_note: str = "") -> str:
    """How much the control rate and the target count change the hybrid's error, against the paper."""
    ours, paper, verdict = _rate_change(details2, details3)
    text = (f"**Comparison with the paper.** Changing the control period (0.25 / 0.4 s) or the number of "
            f"targets (300 / 500) changes our hybrid's error by up to {ours:.2f} percentage points from Table 2's, "
            f"{verdict} the paper's (up to {paper:.1f} points). The targets move {step_mm['A']:.2f} mm (A) / "
            f"{step_mm['B']:.2f} mm (B) per tick.")
    if period_note:
        text += " " + period_note
    return text


def _switch_ends(t4: dict) -> tuple[list[str], float, float]:
    """Table 4's switch steps in order and the error over the path for the first and the last of them."""
    steps = sorted(t4["details"], key=int)
    return steps, t4["details"][steps[0]]["mean"], t4["details"][steps[-1]]["mean"]


def table4_discussion(t4: dict) -> str:
    """The kinematics-only runs after the switch against the hybrid, and the trend over the switch step."""
    ba = t4["before_after_switch_mean_pct"]
    hyb = t4["hybrid_alpha1_B"]["mean"]
    steps, first, last = _switch_ends(t4)
    after = [ba[k]["after"] for k in steps]
    earlier_lower = first < last
    text = (f"**Comparison with the paper.** After the switch the kinematics controller alone tracks at "
            f"{min(after):.2f}-{max(after):.2f} %, against {hyb:.2f} % for the hybrid over the whole path; an "
            f"earlier switch gives a {'lower' if earlier_lower else 'higher'} error over the path "
            f"({first:.2f} % from step {steps[0]}, {last:.2f} % from step {steps[-1]}), "
            f"{'the opposite of' if earlier_lower else 'as in'} the paper (8.7 % from step 100, 3.9 % from 350).")
    jit = t4.get("action_jitter")
    if jit:
        ratios = [jit[k]["kinematics"] / max(jit[k]["hybrid"], 1e-9) for k in steps if k in jit]
        worst = max(ratios)
        text += (f" The action changes per tick after the switch by up to {worst:.1f}x the hybrid's over the "
                 f"same ticks: {'an oscillating' if worst >= 2.0 else 'no oscillating'} kinematics controller "
                 "(the paper saw oscillation after turns).")
    return text


def sim_discussion(sim: dict) -> str:
    """Hybrid against CC on the arms, and whether the hybrid's error grows with the stiffness mismatch."""
    h, cc = (sim.get("Hybrid") or {}).get("mean"), (sim.get("CC") or {}).get("mean")
    if h is None or cc is None:
        return ""
    p = PAPER["sim_study"]
    ours_better = h < cc
    text = (f"**Comparison with the paper.** Ours: the hybrid {'beats' if ours_better else 'does not beat'} the "
            f"CC controller ({h:.2f} % vs {cc:.2f} %); the paper: hybrid {p['Hybrid'][0]} % vs CC {p['CC'][0]} % "
            f"({'the same' if ours_better == (p['Hybrid'][0] < p['CC'][0]) else 'the opposite'} ordering).")
    per_arm = sim.get("per_arm")
    if isinstance(per_arm, list) and per_arm and all(isinstance(a, dict) and "E_pa" in a for a in per_arm):
        by_e: dict = {}
        for a in per_arm:
            if isinstance(a.get("Hybrid"), dict) and isinstance(a.get("CC"), dict):
                by_e.setdefault(float(a["E_pa"]), []).append((a["Hybrid"]["mean"], a["CC"]["mean"]))
        es = sorted(by_e)
        hyb = [float(np.mean([x[0] for x in by_e[e]])) for e in es]
        parts = [f"E = {e / 1e3:g} kPa: hybrid {hm:.1f} %, CC {np.mean([x[1] for x in by_e[e]]):.1f} %"
                 for e, hm in zip(es, hyb)]
        mismatch = np.abs(np.log(np.asarray(es) / 10e3))
        grows = len(es) > 2 and np.corrcoef(mismatch, hyb)[0, 1] > 0.5
        text += (" Mean over nu per Young's modulus: " + "; ".join(parts) + ". Both were tuned at 10 kPa; the "
                 f"hybrid's error {'grows' if grows else 'does not grow'} with the stiffness mismatch "
                 "|log(E / 10 kPa)|.")
    return text


def rate_effect(details2: dict, details3: dict) -> str:
    """One line: the largest change Table 3's rates and target counts make to the hybrid's error."""
    ours, paper, verdict = _rate_change(details2, details3)
    return f"the rate and target count change the hybrid's error by up to {ours:.2f} points, {verdict} the paper's {paper:.1f}."


def switch_trend(t4: dict) -> str:
    """One line: does an earlier switch to kinematics only raise the error (the paper) or lower it?"""
    steps, first, last = _switch_ends(t4)
    word = "raises" if first > last else "lowers"
    like = "as in the paper" if first > last else "unlike the paper"
    return (f"switching at step {steps[0]} instead of {steps[-1]} {word} the error ({last:.2f} -> {first:.2f} %), "
            f"{like} (3.9 -> 8.7 %).")


def hybrid_effect(details2: dict) -> str:
    """One line: on which mismatched group and trajectory the hybrid (Table 2) lowers the LSTM's error, by how
    much, against the paper's reductions."""
    p = PAPER["table2"]
    parts, lowered, total = [], 0, 0
    for group in ("alpha*", "beta*"):
        ours, paper = [], []
        for traj in ("A", "B"):
            before, after = details2[f"{group}-LSTM"][traj]["mean"], details2[f"{group}-Hybrid"][traj]["mean"]
            lowered += after < before
            total += 1
            ours.append(f"{_reduction_pct(before, after):.0f}")
            paper.append(f"{_reduction_pct(p[f'{group}-LSTM'][traj][0], p[f'{group}-Hybrid'][traj][0]):.0f}")
        parts.append(f"{group} {' / '.join(ours)} % (paper {' / '.join(paper)} %)")
    verdict = ("lowers the LSTM's error on alpha* and beta* on both trajectories, as in the paper"
               if lowered == total else
               f"lowers the LSTM's error in {lowered} of {total} group-trajectory pairs, the paper's in all {total}")
    return f"the hybrid {verdict}; reduction A / B: " + ", ".join(parts) + "."
