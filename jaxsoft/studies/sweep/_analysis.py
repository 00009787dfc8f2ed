"""Reading a finished sweep (or a reproduce output) back: tables, summaries, plots, per-variant best w."""

from __future__ import annotations

import csv
import json
import os
import re
from pathlib import Path

import numpy as np

from ..._io import atomic_write
from ._config import SweepConfig, SweepError
from ._engine import build_population
from ._store import chunk_paths, read_manifest


# --- reading and summarising --------------------------------------------------------------------------


def load_errors(out_dir: str | os.PathLike) -> tuple[dict, np.ndarray]:
    """``(manifest, errors (variants, NW, NT, NR, 3))`` of a finished sweep, from the chunk arrays."""
    out_dir = Path(out_dir)
    m = read_manifest(out_dir)
    parts = []
    for i in range(int(m["n_chunks"])):
        _, npz_path = chunk_paths(out_dir, i)
        if not npz_path.exists():
            raise SweepError(f"{out_dir}: chunk {i} is not finished; run the sweep again to complete it")
        with np.load(npz_path) as z:
            parts.append(z["errors"])
    return m, np.concatenate(parts, axis=0)


def load_table(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """A tidy table (``results.csv``, a chunk CSV, or a results folder: all its chunks) as columns:
    numeric columns as float arrays, the others as string arrays."""
    path = Path(path)
    files = sorted((path / "chunks").glob("chunk_*.csv")) if path.is_dir() else [path]
    if not files:
        raise SweepError(f"{path}: no table found")
    rows: list[list[str]] = []
    header = None
    for f in files:
        with open(f, newline="") as fh:
            reader = csv.reader(fh)
            h = next(reader)
            if header is None:
                header = h
            elif h != header:
                raise SweepError(f"{f}: header differs from {files[0]}")
            rows.extend(reader)
    cols = list(zip(*rows)) if rows else [[] for _ in header]
    out = {}
    for name, values in zip(header, cols):
        try:
            out[name] = np.asarray(values, float)
        except ValueError:
            out[name] = np.asarray(values, str)
    return out


def summarise_sweep(out_dir: str | os.PathLike) -> dict:
    """Per population and ``w``: the mean and std over variants of each variant's mean error (averaged over
    trajectories and trials); each variant's best ``w`` (lowest such error) and its distribution.

    A variant whose closed loop diverged (a non-finite error) is counted, not averaged: the means and the
    population's best ``w`` are over the variants whose every run is finite, each variant's best ``w`` over
    the weights where its runs are finite, and a variant with no finite run at any ``w`` has none. The counts
    are ``n_variants_with_nonfinite_runs`` and ``n_variants_nonfinite_at_every_w``."""
    m, errors = load_errors(out_dir)
    config = SweepConfig.from_dict(m["config"])
    population = build_population(config)
    per_variant = errors[..., 0].mean(axis=(2, 3))  # (variants, NW): mean error over trajectories, trials
    weights = np.asarray(config.weights)
    finite = np.isfinite(per_variant)
    all_finite, any_finite = finite.all(axis=1), finite.any(axis=1)
    best = weights[np.argmin(np.where(finite, per_variant, np.inf), axis=1)]
    groups = np.asarray(population.groups)
    out = {"config_hash": m["config_hash"], "weights": weights.tolist(), "n_variants": int(errors.shape[0]),
           "populations": {}}
    for g in dict.fromkeys(population.groups):
        sel = groups == g
        pv = per_variant[sel & all_finite]
        has_best = sel & any_finite
        counts = {f"{w:g}": int(np.sum(best[has_best] == w)) for w in weights}
        mean = pv.mean(axis=0) if len(pv) else None
        out["populations"][g] = {
            "n_variants": int(sel.sum()),
            "error_mean_pct_by_w": None if mean is None else np.round(mean, 4).tolist(),
            "error_std_over_variants_pct_by_w": None if mean is None else np.round(pv.std(axis=0), 4).tolist(),
            "best_w_of_population": None if mean is None else float(weights[np.argmin(mean)]),
            "best_w_per_variant_counts": counts,
            "best_w_per_variant_median": float(np.median(best[has_best])) if has_best.any() else None,
            "n_variants_with_nonfinite_runs": int(np.sum(sel & ~all_finite)),
            "n_variants_nonfinite_at_every_w": int(np.sum(sel & ~any_finite)),
        }
    return out


def plot_summary(out_dir: str | os.PathLike, summary: dict | None = None) -> Path:
    """``summary.png``: error vs ``w`` per population (mean over variants, band one std over variants) and
    the distribution of each variant's best ``w``."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    summary = summarise_sweep(out_dir) if summary is None else summary
    w = np.asarray(summary["weights"])
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4))
    for g, s in summary["populations"].items():
        bad = s.get("n_variants_with_nonfinite_runs", 0)
        if s["error_mean_pct_by_w"] is not None:  # None: no variant of the population ran finite at every w
            mu = np.asarray(s["error_mean_pct_by_w"])
            sd = np.asarray(s["error_std_over_variants_pct_by_w"])
            ax0.plot(w, mu, marker="o", ms=3, label=f"{g} (n={s['n_variants'] - bad}"
                     + (f"; {bad} diverged, left out)" if bad else ")"))
            ax0.fill_between(w, mu - sd, mu + sd, alpha=0.2)
        counts = np.asarray([s["best_w_per_variant_counts"][f"{x:g}"] for x in w])
        width = (w[1] - w[0]) * 0.8 if len(w) > 1 else 0.05
        ax1.bar(w, counts / max(1, counts.sum()), width=width, alpha=0.5, label=g)
    ax0.set_xlabel("w (weight of the kinematics action)")
    ax0.set_ylabel("tracking error (% of working space)")
    ax0.set_title("error vs w (mean over variants, band: std)")
    ax0.legend()
    ax1.set_xlabel("best w of the variant")
    ax1.set_ylabel("fraction of variants")
    ax1.set_title("distribution of each variant's best w")
    ax1.legend()
    fig.tight_layout()
    path = atomic_write(out_dir / "summary.png", lambda f: fig.savefig(f, dpi=100, format="png"))
    plt.close(fig)
    return path


# --- analysis (the notebook's loaders) ----------------------------------------------------------------


def _reproduce_table(out_dir: Path) -> dict[str, np.ndarray]:
    """Rows of a ``jaxsoft reproduce`` output in the sweep table's columns: the per-robot Table 2 runs
    (``stages/table2.json``: w = 0 for the LSTM, the hybrid's w) and the simulation study's per-arm
    errors (``stages/sim_study.json``, with E and nu; the CC controller has no w, so ``w`` is NaN)."""
    rows: list[dict] = []
    t2 = out_dir / "stages" / "table2.json"
    if t2.exists():
        per_robot = json.loads(t2.read_text()).get("result", {}).get("per_robot", {})
        for key, by_traj in per_robot.items():
            m = re.fullmatch(r"(\w+?)-(LSTM|Hybrid w=([0-9.]+))", key)
            if not m:
                continue
            robot = m.group(1)
            w = 0.0 if m.group(2) == "LSTM" else float(m.group(3))
            for traj, st in by_traj.items():
                rows.append({"name": robot, "population": robot.rstrip("0123456789"),
                                 "controller": "lstm" if w == 0 else "hybrid", "w": w, "trajectory": traj,
                                 "error_mean_pct": st["mean"], "error_std_pct": st["std"]})
    sim = out_dir / "stages" / "sim_study.json"
    if sim.exists():
        result = json.loads(sim.read_text()).get("result", {})
        w_h = float(result.get("config", {}).get("w", 0.1) or 0.1) if isinstance(result.get("config"), dict) else 0.1
        for arm in result.get("per_arm", []):
            for ctrl, w in (("LSTM", 0.0), ("Hybrid", w_h), ("CC", float("nan"))):
                if ctrl in arm:
                    rows.append({"name": f"arm_E{arm['E_pa']:g}_nu{arm['nu']:g}", "population": "arm",
                                     "controller": ctrl.lower(), "w": w, "trajectory": "arm",
                                     "youngs_modulus_pa": arm["E_pa"], "poisson_ratio": arm["nu"],
                                     "error_mean_pct": arm[ctrl]["mean"], "error_std_pct": arm[ctrl]["std"]})
    if not rows:
        raise SweepError(f"{out_dir}: a reproduce output without stages/table2.json or stages/sim_study.json results")
    names = list(dict.fromkeys(k for r in rows for k in r))
    table = {}
    for k in names:
        values = [r.get(k, np.nan) for r in rows]
        try:
            table[k] = np.asarray(values, float)
        except (TypeError, ValueError):
            table[k] = np.asarray(["" if isinstance(v, float) and np.isnan(v) else v for v in values], str)
    return table


def analysis_table(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], str]:
    """The rows of a sweep folder (``manifest.json``), a ``results.csv``, or a ``jaxsoft reproduce`` output
    folder (``results.json`` / ``stages/``), as columns; returns ``(table, kind)`` with kind ``"sweep"`` or
    ``"reproduce"``."""
    path = Path(path)
    if path.is_file():
        return load_table(path), "sweep"
    if (path / "manifest.json").exists():
        return load_table(path / "results.csv" if (path / "results.csv").exists() else path), "sweep"
    if (path / "stages").is_dir() or (path / "results.json").exists():
        return _reproduce_table(path), "reproduce"
    raise SweepError(f"{path}: neither a sweep folder (manifest.json) nor a reproduce output (stages/)")


def per_variant_by_w(table: dict[str, np.ndarray]) -> dict:
    """Each variant's mean error per ``w`` (averaged over trajectories and trials).

    Returns ``{"names" (V,), "populations" (V,), "weights" (NW,), "errors" (V, NW) (NaN where a variant
    was not run at that w), "best_w" (V,), "params": {column: (V,)}}``; rows whose ``w`` is NaN (a
    controller without a weight, e.g. CC) are left out.
    """
    keep = np.isfinite(table["w"])
    names_all = table["name"][keep]
    w_all = table["w"][keep]
    err_all = table["error_mean_pct"][keep]
    names = np.asarray(list(dict.fromkeys(names_all)))
    weights = np.unique(w_all)
    index = {n: i for i, n in enumerate(names)}
    vi = np.asarray([index[n] for n in names_all])
    wi = np.searchsorted(weights, w_all)
    total = np.zeros((len(names), len(weights)))
    count = np.zeros_like(total)
    np.add.at(total, (vi, wi), err_all)
    np.add.at(count, (vi, wi), 1)
    with np.errstate(invalid="ignore"):
        errors = total / count
    first = {n: i for i, n in reversed(list(enumerate(names_all)))}
    rows = np.asarray([first[n] for n in names])
    skip = {"w", "trial", "variant", "n_targets", "period_s", "error_mean_pct", "error_std_pct", "error_max_pct"}
    params = {k: v[keep][rows] for k, v in table.items() if v.dtype.kind == "f" and k not in skip}
    filled = np.where(np.isnan(errors), np.inf, errors)
    return {"names": names, "populations": table["population"][keep][rows], "weights": weights,
            "errors": errors, "best_w": weights[np.argmin(filled, axis=1)], "params": params}


def _at_w(weights: list, errors: list | None, w: float):
    if errors is None:
        return None
    hits = [i for i, x in enumerate(weights) if abs(x - w) < 1e-9]
    return None if not hits else float(errors[hits[0]])


def levels_table(summary: dict) -> dict:
    """A sweep's populations (for example the levels of ``--memory-scales``) side by side, from
    :func:`summarise_sweep`'s summary, with sentences computed from the figures.

    Returns ``{"columns", "rows", "levels": [{"population", "lstm_alone", "w0.1", "k_alone", "best_w",
    "best_w_error", "best_w_per_variant_median"}], "sentences": {"best_w", "lstm_vs_k", "w0.1_vs_best",
    "best_error_trend"}}``: errors in % (means over each population's finite variants; ``None`` where the
    grid lacks that ``w`` or no variant is finite); a sentence whose figures are missing is left out. Each
    sentence says the opposite when the figures do.
    """
    weights = list(summary["weights"])
    levels = []
    for g, s in summary["populations"].items():
        e = s["error_mean_pct_by_w"]
        levels.append({"population": g, "lstm_alone": _at_w(weights, e, 0.0), "w0.1": _at_w(weights, e, 0.1),
                       "k_alone": _at_w(weights, e, 1.0), "best_w": s["best_w_of_population"],
                       "best_w_error": None if e is None else float(min(e)),
                       "best_w_per_variant_median": s["best_w_per_variant_median"],
                       "variants_with_nonfinite_runs": s["n_variants_with_nonfinite_runs"]})
    f2 = lambda x: "-" if x is None else f"{x:.2f}"  # noqa: E731
    fw = lambda x: "-" if x is None else f"{x:g}"  # noqa: E731
    rows = [[x["population"], f2(x["lstm_alone"]), f2(x["w0.1"]), f2(x["k_alone"]), fw(x["best_w"]),
             f2(x["best_w_error"]), fw(x["best_w_per_variant_median"])] for x in levels]
    out = {"columns": ["population", "LSTM alone (w = 0)", "paper's w = 0.1", "K alone (w = 1)",
                       "best w of the population", "best w's error", "median of each variant's best w"],
           "rows": rows, "levels": levels, "sentences": {}}
    said = out["sentences"]
    done = [x for x in levels if x["best_w"] is not None]
    if done:
        ws = [x["best_w"] for x in done]
        if len(set(ws)) == 1:
            said["best_w"] = f"The best fixed w is {ws[0]:g} in every population."
        else:
            trend = ("falls" if all(b <= a for a, b in zip(ws, ws[1:])) else
                     "rises" if all(b >= a for a, b in zip(ws, ws[1:])) else "moves")
            said["best_w"] = (f"The best fixed w {trend} from {ws[0]:g} ({done[0]['population']}) to {ws[-1]:g} "
                              f"({done[-1]['population']}), over " + ", ".join(f"{w:g}" for w in ws) + ".")
        both = [x for x in done if x["lstm_alone"] is not None and x["k_alone"] is not None]
        if both:
            lstm_wins = [x["population"] for x in both if x["lstm_alone"] < x["k_alone"]]
            said["lstm_vs_k"] = (f"The LSTM alone is below K alone in {len(lstm_wins)} of {len(both)} populations"
                                 + (f" ({', '.join(lstm_wins)})" if lstm_wins else "") + ".")
        paper = [x for x in done if x["w0.1"] is not None and x["best_w_error"]]
        if paper:
            ratios = [x["w0.1"] / x["best_w_error"] for x in paper]
            said["w0.1_vs_best"] = (f"The paper's w = 0.1 gives {min(ratios):.2f}-{max(ratios):.2f} times the best "
                                    "fixed w's error.")
        errs = [x["best_w_error"] for x in done]
        if len(errs) > 1:
            trend = ("grows" if all(b >= a for a, b in zip(errs, errs[1:])) else
                     "falls" if all(b <= a for a, b in zip(errs, errs[1:])) else "is not monotone")
            said["best_error_trend"] = (f"The best fixed w's error {trend} from population to population "
                                        f"({', '.join(f'{e:.2f}' for e in errs)} %).")
    return out
