"""``jaxsoft identify``'s outputs: ``twin.json`` (a robot file), ``identify.json``, ``report.md`` and
``heldout.png`` (the data against the twin and the LSTM forward model over a held-out stretch)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from .._io import atomic_write_text
from .._io import json_default as _json_default
from ..plants._robot_file import save_robot
from ._identify import IdentifyResult

#: Files ``write_outputs`` writes in its folder.
OUTPUT_FILES = ("twin.json", "identify.json", "report.md", "heldout.png")


def plot_heldout(result: IdentifyResult, path: str | os.PathLike, n_periods: int = 200) -> Path:
    """A PNG of the measured positions against the twin's (and the LSTM forward model's) over the first
    ``n_periods`` held-out periods, both axes against time (s)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = result.heldout
    n = min(n_periods, len(h["t"]))
    t = h["t"][:n] * result.period_s
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(t, h["positions"][:n, i], "k.", ms=3, label="data")
        ax.plot(t, h["twin"][:n, i], "C0-", lw=1.2,
                label=f"twin ({result.prediction['twin']['free_run_pct']:.2f} %)")
        if h.get("lstm") is not None:
            ax.plot(t, h["lstm"][:n, i], "C1--", lw=1.0,
                    label=f"LSTM forward ({result.prediction['lstm']['free_run_pct']:.2f} %)")
        ax.set_ylabel(f"{'xy'[i]} (mm)")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title("held-out free run (error: % of the working space)", fontsize=9)
    axes[1].set_xlabel("time (s)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _fmt(v) -> str:
    if v is None:
        return "-"
    return f"{v:.4g}"


def report_markdown(result: IdentifyResult, data_name: str) -> str:
    """The report: the prediction table, the fitted parameters with their uncertainty, the ones the data
    cannot inform, and the fingerprints side by side."""
    pr = result.prediction
    f = result.fit
    lines = [f"# Twin of {data_name}", "",
             f"Plant model `{result.model}`, period {result.period_s:g} s; {f['n_samples']} samples, "
             f"{f['n_fitted']} fitted, the last {f['n_held_out']} held out. Solver: optimistix Levenberg-Marquardt, "
             f"{f['steps']} of at most {f['max_steps']} steps ({'converged' if f['converged'] else 'step limit'}); "
             f"residual std {f['sigma_mm']:.3f} mm per coordinate.", "",
             "## Held-out prediction (% of the working space)", "",
             "| model | free run | k-step (k = %d) |" % f["config"]["k_step"], "| --- | --- | --- |"]
    names = {"twin": "twin (fitted plant)", "lstm": "LSTM forward model", "arx": "linear ARX (2, 2)",
             "cubic": "memory-free cubic map"}
    for key in ("twin", "lstm", "arx", "cubic"):
        if key in pr:
            lines.append(f"| {names[key]} | {pr[key]['free_run_pct']:.2f} | {pr[key]['k_step_pct']:.2f} |")
    if "lstm" in pr and pr["twin"]["free_run_pct"] > 1.5 * pr["lstm"]["free_run_pct"]:
        lines += ["", f"The plant's physics does not reach these data: the twin's free-run error is "
                  f"{pr['twin']['free_run_pct'] / pr['lstm']['free_run_pct']:.1f} times the LSTM forward model's."]
    lines += ["", "## Fitted parameters", "", "| parameter | value | sd | identifiable |", "| --- | --- | --- | --- |"]
    for label, row in result.parameters.items():
        if row["identifiable"]:
            lines.append(f"| {label} | {_fmt(row['value'])} | {_fmt(row['sd'])} | yes |")
    if f.get("static_gains"):
        lines += ["", "Quasi-static bend per bar (rad / bar), gain over stiffness (what a slow response informs):", ""]
        for label, row in f["static_gains"].items():
            rel = "-" if row["relative_sd"] is None else f"{100 * row['relative_sd']:.1f} %"
            lines.append(f"- {label}: {row['value']:.4g} (relative sd {rel})")
    lines += ["", "## Not identifiable from these data (not results)", ""]
    if result.non_identifiable:
        for label in result.non_identifiable:
            lines.append(f"- {label}: {result.parameters[label]['reason']} (value left at {_fmt(result.parameters[label]['value'])})")
    else:
        lines.append("- none")
    if f["flat_directions"]:
        lines += ["", f"Flat directions (singular value below {f['flat_rtol']:g} of the largest):"]
        for d in f["flat_directions"]:
            load = ", ".join(f"{k} {v:+.2f}" for k, v in d["loadings"].items())
            lines.append(f"- {d['relative_singular_value']:.2e}: {load}")
    fd, ft = result.fingerprints["data"], result.fingerprints["twin"]
    lines += ["", "## Fingerprint: data and twin", "", "| figure | data | twin |", "| --- | --- | --- |"]
    for label, get in (("FIR share lag 0", lambda x: x["fir"]["share_lag0"]),
                       ("FIR share lags 0-3", lambda x: x["fir"]["share_lags_0_3"]),
                       ("FIR share beyond 10", lambda x: x["fir"]["share_beyond"]),
                       ("cubic residual %", lambda x: x["cubic"]["residual_pct"]),
                       ("ARX free run %", lambda x: x["arx"]["free_run_pct"])):
        lines.append(f"| {label} | {get(fd):.3f} | {get(ft):.3f} |")
    lines += ["", "Definitions: `jaxsoft.identify` module docstrings; errors are mean 100 |error| / side, side = "
              f"{f['side']:.2f} mm (the largest span of the data's positions).", ""]
    return "\n".join(lines)


def write_outputs(result: IdentifyResult, out: str | os.PathLike, *, data_path: str, command: str | None = None,
                  name: str = "twin") -> dict:
    """Write ``OUTPUT_FILES`` into ``out``; return ``{file: path}``.

    Args:
        result: :func:`identify`'s result.
        out: the output folder (created).
        data_path: the dataset fitted (recorded as provenance).
        command: the command line (provenance).
        name: the twin's name in ``twin.json``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    from ..learn._dataset import package_version

    provenance = {"data": str(data_path), "command": command, "package_version": package_version(),
                  "solver": "optimistix.LevenbergMarquardt", "fit": {k: result.fit[k] for k in
                                                                    ("steps", "converged", "sigma_mm", "config")},
                  "non_identifiable": result.non_identifiable}
    save_robot(out / "twin.json", result.params, name=name, model=result.model, period_s=result.period_s,
               observation_map=result.observation_map.to_json(), provenance=provenance, layout=result.layout,
               workspace=result.fit.get("plant_workspace"))
    doc = result.to_json()
    doc["data"] = str(data_path)
    doc["command"] = command
    atomic_write_text(out / "identify.json", json.dumps(doc, indent=2, default=_json_default) + "\n")
    atomic_write_text(out / "report.md", report_markdown(result, Path(data_path).name))
    plot_heldout(result, out / "heldout.png")
    return {f: str(out / f) for f in OUTPUT_FILES}


