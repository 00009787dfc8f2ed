"""The interchange study's figures of merit: the interchangeability ratio per robot and its distribution per
shared controller; per-robot rows (CSV), the report section and the two figures."""

from __future__ import annotations

import csv
import io

import numpy as np

from ._config import counterpart

__all__ = ["summarise", "rows_csv", "interchange_markdown", "plot_ratios", "plot_distance", "write_outputs", "BOTH",
           "LIMIT"]

#: The ratio a shared controller should stay at or below on most robots (the issue's yardstick).
LIMIT = 1.5
#: The key of the figures over both trajectories (each robot's mean error over them, then the ratio).
BOTH = "A+B"


def _errors(raw: dict) -> tuple[dict, list]:
    """``{controller: (N, NT) mean over trials}`` and the trajectory names."""
    trajs = list(raw["config"]["trajectories"])
    names = list(raw["shared"]) + list(raw["specific"])
    out = {n: np.asarray([[np.mean(r["errors"][n][t]) for t in trajs] for r in raw["robots"]]) for n in names}
    return out, trajs


def _stats(ratio: np.ndarray) -> dict:
    return {"median": float(np.median(ratio)), "p90": float(np.percentile(ratio, 90)),
            "p95": float(np.percentile(ratio, 95)), "share_le_1.5": float(np.mean(ratio <= LIMIT)),
            "n": int(ratio.size)}


def summarise(raw: dict) -> dict:
    """The ratios of :func:`~jaxsoft.studies.interchange.run_interchange`'s raw results.

    For every robot and trajectory (and ``A+B``, the mean error over the trajectories), a shared
    controller's **interchangeability ratio** is its error divided by that of the robot-specific controller
    of its family (``ratio_family``; the LSTM trained on that robot for the LSTMs, the hybrid with it for the
    hybrids), and divided by the best robot-specific controller of any family (``ratio_best``).

    Returns:
        ``{"per_controller": {name: {"error_pct": {traj: mean}, "counterpart", "ratio_family": {traj:
        stats}, "ratio_best": {traj: stats}}}, "specific": {name: {"error_pct": {traj: mean}}},
        "best_shared": {...}, "robots": N}``, each stats ``{median, p90, p95, share_le_1.5, n}``.
    """
    err, trajs = _errors(raw)
    keys = trajs + ([BOTH] if len(trajs) > 1 else [])

    def col(e, t):
        return e.mean(axis=1) if t == BOTH else e[:, trajs.index(t)]

    best_spec = {t: np.min([col(err[n], t) for n in raw["specific"]], axis=0) for t in keys}
    per = {}
    for name in raw["shared"]:
        cp = counterpart(name)
        cp = cp if cp in err else None
        per[name] = {
            "error_pct": {t: float(col(err[name], t).mean()) for t in keys},
            "counterpart": cp,
            "ratio_family": {t: _stats(col(err[name], t) / col(err[cp], t)) for t in keys} if cp else None,
            "ratio_best": {t: _stats(col(err[name], t) / best_spec[t]) for t in keys},
        }
    spec = {n: {"error_pct": {t: float(col(err[n], t).mean()) for t in keys}} for n in raw["specific"]}
    k = keys[-1]
    best = min(per, key=lambda n: per[n]["ratio_best"][k]["p95"])
    b = per[best]["ratio_best"][k]
    return {
        "robots": len(raw["robots"]),
        "trajectories": trajs,
        "per_controller": per,
        "specific": spec,
        "best_shared": {"name": best, "over": k, "p95": b["p95"], "median": b["median"],
                        "share_le_1.5": b["share_le_1.5"], "p95_minus_1.5": b["p95"] - LIMIT},
        "definition": ("ratio = a shared controller's mean tracking error on a robot / that of the controller "
                       "trained on that robot's own data (its family's: ratio_family; the best of any family: "
                       "ratio_best); A+B: each robot's mean error over the trajectories"),
    }


def rows_csv(raw: dict) -> str:
    """One row per robot, trajectory and controller: its error, and for a shared controller both ratios."""
    err, trajs = _errors(raw)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["robot", "id", "distance", "trajectory", "controller", "shared", "error_pct", "ratio_family",
                "ratio_best"])
    for i, r in enumerate(raw["robots"]):
        for j, t in enumerate(trajs):
            best = min(err[n][i, j] for n in raw["specific"])
            for name in list(raw["shared"]) + list(raw["specific"]):
                e = err[name][i, j]
                cp = counterpart(name) if name in raw["shared"] else None
                rf = e / err[cp][i, j] if cp in err else ""
                rb = e / best if name in raw["shared"] else ""
                w.writerow([r["robot"], r["id"], r["distance"], t, name, int(name in raw["shared"]), f"{e:.4f}",
                            rf if rf == "" else f"{rf:.4f}", rb if rb == "" else f"{rb:.4f}"])
    return buf.getvalue()


def interchange_markdown(raw: dict, summary: dict) -> str:
    """The report section: the ratio's distribution per shared controller, the robot-specific errors, and
    sentences computed from the figures."""
    k = summary["trajectories"][-1] if len(summary["trajectories"]) == 1 else BOTH
    c = raw["config"]
    lines = [
        f"Interchangeability on {summary['robots']} robots of the mold of {raw['source']} ({raw['plant_description']}); "
        f"{c['samples']} samples per robot for every network, {c['lstm']}, trajectories "
        f"{', '.join(summary['trajectories'])}, {c['trials']} trial(s), {c['n_targets']} targets. "
        f"Ratio over {k}: {summary['definition']}.",
        "",
        "| shared controller | error (%) | vs own family: median / p95 / share <= 1.5 | vs best own: median / p90 / p95 / share <= 1.5 |",
        "| --- | --- | --- | --- |",
    ]
    for name, p in summary["per_controller"].items():
        rf = p["ratio_family"][k] if p["ratio_family"] else None
        fam = f"{rf['median']:.2f} / {rf['p95']:.2f} / {100 * rf['share_le_1.5']:.0f} % ({p['counterpart']})" if rf else "-"
        rb = p["ratio_best"][k]
        lines.append(f"| {name} | {p['error_pct'][k]:.2f} | {fam} | {rb['median']:.2f} / {rb['p90']:.2f} / "
                     f"{rb['p95']:.2f} / {100 * rb['share_le_1.5']:.0f} % |")
    lines += ["", "| robot-specific controller | error (%) |", "| --- | --- |"]
    lines += [f"| {n} | {p['error_pct'][k]:.2f} |" for n, p in summary["specific"].items()]
    b = summary["best_shared"]
    gap = b["p95_minus_1.5"]
    where = (f"{gap:.2f} above" if gap > 0 else f"{-gap:.2f} below") + f" {LIMIT}"
    lines += ["", f"The shared controller with the lowest 95th percentile of the ratio against the best "
              f"robot-specific controller is **{b['name']}**: median {b['median']:.2f}, 95th percentile "
              f"{b['p95']:.2f} ({where}); {100 * b['share_le_1.5']:.0f} % of the robots at or below {LIMIT}."]
    paper = summary["per_controller"].get("hybrid w=0.1 (source LSTM)")
    if paper and paper["ratio_family"]:
        rf = paper["ratio_family"][k]
        verdict = "within" if rf["p95"] <= LIMIT else "beyond"
        lines.append(f"The paper's hybrid (the source robot's LSTM, w = 0.1) against the same hybrid with each robot's "
                     f"own LSTM: median {rf['median']:.2f}, 95th percentile {rf['p95']:.2f}, {verdict} {LIMIT} on 95 % "
                     "of the robots.")
    return "\n".join(lines) + "\n"


def _ratio_arrays(raw: dict, key: str = BOTH) -> dict:
    err, trajs = _errors(raw)
    col = (lambda e: e.mean(axis=1)) if key == BOTH else (lambda e: e[:, trajs.index(key)])
    best = np.min([col(err[n]) for n in raw["specific"]], axis=0)
    return {n: col(err[n]) / best for n in raw["shared"]}


def plot_ratios(raw: dict, path: str, key: str | None = None) -> str:
    """Box plots of the ratio against the best robot-specific controller, one per shared controller."""
    from ..._plots import _plt, save_figure

    plt = _plt()
    key = key or (BOTH if len(raw["config"]["trajectories"]) > 1 else raw["config"]["trajectories"][0])
    ratios = _ratio_arrays(raw, key)
    fig, ax = plt.subplots(figsize=(8, 0.45 * len(ratios) + 1.5))
    names = list(ratios)[::-1]
    ax.boxplot([ratios[n] for n in names], vert=False, whis=(5, 95))
    ax.set_yticks(range(1, len(names) + 1), names)
    ax.axvline(1.0, color="k", lw=0.8)
    ax.axvline(LIMIT, color="tab:red", ls="--", lw=1, label=f"ratio {LIMIT}")
    ax.set_xscale("log")
    ax.set_xlabel(f"error / best robot-specific controller's ({key}; whiskers 5-95 %)")
    ax.set_title(f"Interchangeability on {len(raw['robots'])} robots of {raw['source']}'s mold")
    ax.legend(loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)
    return path


def plot_distance(raw: dict, path: str, names: tuple[str, ...] = (), key: str | None = None) -> str:
    """Ratio against the best robot-specific controller versus the robot's distance from the source."""
    from ..._plots import _plt, save_figure

    plt = _plt()
    key = key or (BOTH if len(raw["config"]["trajectories"]) > 1 else raw["config"]["trajectories"][0])
    ratios = _ratio_arrays(raw, key)
    names = names or tuple(n for n in ("hybrid w=0.1 (source LSTM)", "adaptive hybrid (source LSTM)", "K alone")
                           if n in ratios)
    d = np.asarray([r["distance"] for r in raw["robots"]])
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for n in names:
        ax.scatter(d, ratios[n], s=12, alpha=0.7, label=n)
    ax.axhline(LIMIT, color="tab:red", ls="--", lw=1)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel(f"distance from {raw['source']} (RMS deviation in population standard deviations)")
    ax.set_ylabel(f"ratio to best robot-specific ({key})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    return path


def write_outputs(raw: dict, out: str, *, plot: bool = True) -> dict:
    """Write the study's products into ``out``: ``interchange.json`` (configuration, summary, timings, the
    shared networks' index), ``robots.csv`` (:func:`rows_csv`), ``interchange.md`` (:func:`interchange_markdown`)
    and, with ``plot``, ``interchange_ratios.png`` and ``interchange_distance.png``. Returns the JSON dict."""
    import json
    import os

    from ..._io import atomic_write_text

    summary = summarise(raw)
    result = {"config": raw["config"], "plant": raw["plant"], "source": raw["source"], "summary": summary,
              "time": raw["time"], "shared_networks": raw["shared_networks"]}
    atomic_write_text(os.path.join(out, "interchange.json"), json.dumps(result, indent=1))
    atomic_write_text(os.path.join(out, "robots.csv"), rows_csv(raw))
    atomic_write_text(os.path.join(out, "interchange.md"), interchange_markdown(raw, summary))
    if plot:
        plot_ratios(raw, os.path.join(out, "interchange_ratios.png"))
        plot_distance(raw, os.path.join(out, "interchange_distance.png"))
    return result
