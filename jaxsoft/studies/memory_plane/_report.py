"""The memory plane's figures of merit per cell, the real robots' places on the plane, the table, the report
and the figure."""

from __future__ import annotations

import numpy as np

from ._config import REAL_ROBOTS

__all__ = ["summarise", "sentences", "plane_markdown", "plot_plane", "write_outputs", "CONTROLLERS", "FINGERPRINT_KEYS"]

#: The controllers of the plane's table, in order (the keys of each cell's ``error_pct``).
PAPER_W = "paper's w=0.1"
CONTROLLERS = ("K alone", "LSTM alone", PAPER_W, "best fixed w", "adaptive hybrid")
#: The fingerprint figures a real robot is placed by.
FINGERPRINT_KEYS = ("share_lag0", "share_lags_0_3", "share_beyond")


def _cell_summary(cell: dict, weights: list, trajs: list) -> dict:
    e_w = np.asarray(cell["errors_w"], float)  # (N, NW, NT)
    e_ad = np.asarray(cell["errors_adaptive"], float)  # (N, NT)
    n = e_w.shape[0]
    finite = np.all(np.isfinite(e_w), axis=(1, 2)) & np.all(np.isfinite(e_ad), axis=1)
    out = {"variants": int(n), "variants_finite": int(finite.sum()),
           "variants_nonfinite_somewhere": int(n - finite.sum())}
    if not finite.any():
        out.update(error_pct={k: None for k in CONTROLLERS}, best_w=None, error_by_w=None, median_own_best_w=None)
        return out
    both_w = e_w[finite].mean(axis=2)  # (n, NW): each variant's mean over the trajectories
    both_ad = e_ad[finite].mean(axis=1)
    by_w = both_w.mean(axis=0)
    i_best = int(np.argmin(by_w))
    w0, w1, w01 = weights.index(0.0), weights.index(1.0), (weights.index(0.1) if 0.1 in weights else None)
    out["error_pct"] = {
        "K alone": float(by_w[w1]), "LSTM alone": float(by_w[w0]),
        PAPER_W: None if w01 is None else float(by_w[w01]),
        "best fixed w": float(by_w[i_best]), "adaptive hybrid": float(both_ad.mean()),
    }
    out["best_w"] = float(weights[i_best])
    out["error_by_w"] = [float(v) for v in by_w]
    out["median_own_best_w"] = float(np.median(np.asarray(weights)[np.argmin(both_w, axis=1)]))
    out["per_trajectory"] = {t: {"K alone": float(e_w[finite][:, w1, j].mean()),
                                 "LSTM alone": float(e_w[finite][:, w0, j].mean()),
                                 "adaptive hybrid": float(e_ad[finite][:, j].mean())} for j, t in enumerate(trajs)}
    # how much the network adds over the static map: K alone's error over the best fixed blend's
    out["k_over_best"] = float(by_w[w1] / by_w[i_best])
    out["lstm_over_k"] = float(by_w[w0] / by_w[w1])
    return out


def _place(cells: list, robot: dict) -> dict:
    """The cell whose source fingerprint is nearest a real robot's (the centres of its measured ranges; shares
    are fractions, so plain Euclidean distance), and whether it falls inside every range."""
    centre = np.asarray([np.mean(robot[k]) for k in FINGERPRINT_KEYS])
    fps = np.asarray([[c["fingerprint"][k] for k in FINGERPRINT_KEYS] for c in cells])
    d = np.sqrt(((fps - centre) ** 2).sum(axis=1))
    i = int(np.argmin(d))
    inside = [all(lo - 1e-9 <= c["fingerprint"][k] <= hi + 1e-9 for k, (lo, hi) in robot.items()) for c in cells]
    return {"nearest_cell": i, "label": cells[i]["label"], "distance": float(d[i]),
            "inside_ranges": bool(inside[i]), "cells_inside_ranges": [j for j, v in enumerate(inside) if v],
            "ranges": {k: list(v) for k, v in robot.items()}}


def summarise(raw: dict) -> dict:
    """Per cell: the population's mean error (%, over both trajectories and the variants that run finite at
    every w) of K alone, the LSTM alone, the paper's w = 0.1, the best fixed w and the adaptive hybrid, the
    best w, the median of each variant's own best w and the source robot's fingerprint; the real robots'
    places on the plane; and the plane's answers (where the LSTM beats K, where the blend helps)."""
    c = raw["config"]
    weights, trajs = [float(w) for w in c["weights"]], list(c["trajectories"])
    cells = []
    for cell in raw["cells"]:
        s = _cell_summary(cell, weights, trajs)
        s.update({k: cell[k] for k in ("cell", "label", "line_scale", "relaxation_scale", "line_tau_s",
                                       "relaxation_share", "fingerprint", "lstm_test_error_pct")})
        cells.append(s)
    ok = [x for x in cells if x["error_pct"]["K alone"] is not None]
    lstm_beats_k = [x["label"] for x in ok if x["error_pct"]["LSTM alone"] < x["error_pct"]["K alone"]]
    blend_helps = [x["label"] for x in ok if x["best_w"] < 1.0]
    adaptive_beats_k = [x["label"] for x in ok if x["error_pct"]["adaptive hybrid"] < x["error_pct"]["K alone"]]
    adaptive_beats_best = [x["label"] for x in ok
                           if x["error_pct"]["adaptive hybrid"] < x["error_pct"]["best fixed w"]]
    biggest = max(ok, key=lambda x: x["k_over_best"]) if ok else None
    return {
        "cells": cells,
        "line_scales": list(c["line_scales"]), "relaxation_scales": list(c["relaxation_scales"]),
        "weights": weights, "trajectories": trajs, "source": raw["source"], "plant": raw["plant"],
        "real_robots": {name: _place(raw["cells"], robot) for name, robot in REAL_ROBOTS.items()},
        "answers": {
            "cells": len(cells), "cells_with_finite_runs": len(ok),
            "lstm_alone_beats_k": lstm_beats_k, "best_w_below_1": blend_helps, "adaptive_beats_k": adaptive_beats_k,
            "adaptive_beats_best_fixed": adaptive_beats_best,
            "largest_gain_of_the_blend": None if biggest is None else {
                "label": biggest["label"], "k_over_best": biggest["k_over_best"], "best_w": biggest["best_w"]},
        },
        "definition": ("error = mean tracking error in % of the working space over trajectories "
                       + "+".join(trajs) + " and over the cell's variants that run finite under every controller; "
                       "best fixed w = the w of the grid with the lowest such mean; k_over_best = K alone's error "
                       "over the best fixed w's (1: the LSTM adds nothing)"),
    }


def _fmt(v, nd=2):
    return "-" if v is None else f"{v:.{nd}f}"


def sentences(summary: dict) -> dict[str, str]:
    """The plane's answers in words, each computed from the summary's figures (keyed, in report order)."""
    a = summary["answers"]
    n = a["cells_with_finite_runs"]
    out = {}
    k = len(a["lstm_alone_beats_k"])
    out["lstm_vs_k"] = (f"The LSTM alone beats K alone in {k} of {n} cells"
                        + (f" ({', '.join(a['lstm_alone_beats_k'])})." if 0 < k <= 8 else "."))
    k = len(a["best_w_below_1"])
    out["blend_vs_k"] = (f"A blend with some LSTM (best fixed w below 1) beats K alone in {k} of {n} cells; "
                         + ("K alone is the best fixed controller everywhere else." if k < n else "in every cell."))
    k = len(a["adaptive_beats_k"])
    out["adaptive_vs_k"] = f"The adaptive hybrid beats K alone in {k} of {n} cells."
    k = len(a.get("adaptive_beats_best_fixed", []))
    out["adaptive_vs_best"] = f"The adaptive hybrid beats the best fixed w in {k} of {n} cells."
    ratios = [x["lstm_over_k"] for x in summary["cells"] if x.get("lstm_over_k") is not None]
    if ratios:
        out["lstm_over_k_range"] = (f"Across the plane the LSTM alone's error is {min(ratios):.2f} to "
                                    f"{max(ratios):.2f} times K alone's.")
    g = a["largest_gain_of_the_blend"]
    if g is not None:
        out["largest_gain"] = (f"The blend gains most over K alone at {g['label']}: K alone's error is "
                               f"{g['k_over_best']:.2f} times the best fixed w's (w = {g['best_w']:g}).")
    for i, (name, p) in enumerate(summary["real_robots"].items()):
        where = "inside" if p["inside_ranges"] else "outside"
        out[f"real_robot_{i}"] = (f"The {name}'s fingerprint is nearest cell {p['label']} (distance "
                                  f"{p['distance']:.3f} in FIR shares; that cell's fingerprint is {where} the "
                                  f"robot's measured ranges; {len(p['cells_inside_ranges'])} cells are inside them).")
    return out


def _sentences(summary: dict) -> list[str]:
    return list(sentences(summary).values())


def plane_markdown(summary: dict) -> str:
    """The plane's table (one row per cell) and the computed sentences."""
    head = ("| s | r | line tau (s) | relaxation share | FIR lag 0 | lags 0-3 | beyond 10 | cubic resid. % | "
            "LSTM test % | K alone | LSTM alone | w=0.1 | best w (error) | adaptive | variants finite |")
    lines = [f"### The memory plane ({summary['plant']}, source {summary['source']})", "", head,
             "|" + " --- |" * (head.count("|") - 1)]
    for x in summary["cells"]:
        e, f = x["error_pct"], x["fingerprint"]
        lines.append(
            f"| {x['line_scale']:g} | {x['relaxation_scale']:g} | {x['line_tau_s']:.2f} | {x['relaxation_share']:.2f} "
            f"| {f['share_lag0']:.2f} | {f['share_lags_0_3']:.2f} | {f['share_beyond']:.2f} "
            f"| {f['cubic_residual_pct']:.1f} | {x['lstm_test_error_pct']:.2f} | {_fmt(e['K alone'])} "
            f"| {_fmt(e['LSTM alone'])} | {_fmt(e[PAPER_W])} "
            f"| {_fmt(x['best_w'], 1)} ({_fmt(e['best fixed w'])}) | {_fmt(e['adaptive hybrid'])} "
            f"| {x['variants_finite']}/{x['variants']} |")
    lines += ["", "Errors: " + summary["definition"] + ".", ""]
    lines += [f"- {s}" for s in _sentences(summary)]
    return "\n".join(lines) + "\n"


def plot_plane(summary: dict, path: str) -> str:
    """Six panels over the plane (line time scale across, relaxation scale up): the errors of K alone, the
    LSTM alone, the paper's w = 0.1, the best fixed w (its w written in the cell) and the adaptive hybrid,
    and the source's FIR lag-0 share; each real robot's nearest cell marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    S, R = summary["line_scales"], summary["relaxation_scales"]
    grid = {(x["line_scale"], x["relaxation_scale"]): x for x in summary["cells"]}

    def field(get):
        return np.asarray([[np.nan if get(grid[(s, r)]) is None else get(grid[(s, r)]) for s in S] for r in R], float)

    panels = [(name, field(lambda x, n=name: x["error_pct"][n]), "% of working space") for name in CONTROLLERS]
    panels.append(("source's FIR share at lag 0", field(lambda x: x["fingerprint"]["share_lag0"]), "share"))
    from matplotlib.patches import Rectangle

    fig, axes = plt.subplots(2, 3, figsize=(14, 9), constrained_layout=True)
    marks = {name: summary["cells"][p["nearest_cell"]] for name, p in summary["real_robots"].items()}
    styles = dict(zip(summary["real_robots"], (dict(ec="r", ls="-"), dict(ec="m", ls="--"))))
    taus = {x["line_scale"]: x["line_tau_s"] for x in summary["cells"]}
    for ax, (title, z, unit) in zip(axes.ravel(), panels):
        # each panel its own colour scale (the LSTM alone can be ten times K's error); the values are written in
        top = np.nanmax(z) if np.isfinite(z).any() else 1.0
        im = ax.imshow(z, origin="lower", cmap="viridis", aspect="auto", vmin=0.0, vmax=max(1e-9, top))
        for i in range(len(R)):
            for j in range(len(S)):
                v = z[i, j]
                txt = "nan" if not np.isfinite(v) else f"{v:.2f}"
                if title == "best fixed w" and grid[(S[j], R[i])]["best_w"] is not None:
                    txt += f"\nw={grid[(S[j], R[i])]['best_w']:g}"
                dark = np.isfinite(v) and v > 0.6 * top
                ax.text(j, i, txt, ha="center", va="center", fontsize=7, color="k" if dark else "w")
        for name, cell in marks.items():
            j, i = S.index(cell["line_scale"]), R.index(cell["relaxation_scale"])
            ax.add_patch(Rectangle((j - 0.47, i - 0.47), 0.94, 0.94, fill=False, lw=2.0,
                                   label=f"nearest to the {name}", **styles[name]))
        ax.set_xticks(range(len(S)), [f"{s:g}\n({taus[s]:.2g} s)" for s in S])
        ax.set_yticks(range(len(R)), [f"{r:g}" for r in R])
        ax.set_xlabel("line time scale s (line time constant)")
        ax.set_ylabel("relaxation scale r")
        ax.set_title(title)
        fig.colorbar(im, ax=ax, label=unit)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize=8)
    fig.suptitle(f"Which physics makes the LSTM necessary ({summary['plant']}, mean over trajectories "
                 f"{'+'.join(summary['trajectories'])})")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_outputs(raw: dict, out: str, *, plot: bool = True) -> dict:
    """``memory_plane.json`` (raw results and summary), ``memory_plane.md`` and ``memory_plane.png`` in ``out``;
    returns ``{"summary", "files"}``."""
    import json
    import os

    from ..._io import atomic_write_text

    summary = summarise(raw)
    files = {"json": os.path.join(out, "memory_plane.json"), "markdown": os.path.join(out, "memory_plane.md")}
    atomic_write_text(files["json"], json.dumps({"raw": raw, "summary": summary}))
    atomic_write_text(files["markdown"], plane_markdown(summary))
    if plot:
        files["figure"] = plot_plane(summary, os.path.join(out, "memory_plane.png"))
    return {"summary": summary, "files": files}
