"""The report's comparisons follow the figures: made-up figures both ways give opposite sentences."""

import pytest

from jaxsoft.studies.reproduce._discussion import (
    compare,
    sim_discussion,
    table1_gru_comparison,
    table1_ranking,
    table2_discussion,
    table3_discussion,
    table4_discussion,
)


def _ms(mean, std=1.0):
    return {"mean": mean, "std": std}


def _t2(alpha0, a_lstm, a_hyb, b_lstm, b_hyb):
    rows = {"alpha0-LSTM": alpha0, "alpha*-LSTM": a_lstm, "alpha*-Hybrid": a_hyb, "beta*-LSTM": b_lstm,
            "beta*-Hybrid": b_hyb}
    return {k: {"A": _ms(v), "B": _ms(v)} for k, v in rows.items()}


def test_compare_words():
    assert compare(1.0, 3.4) == "below"
    assert compare(5.0, 3.4) == "above"
    assert compare(3.45, 3.4) == "about equal to"


def test_table2_text_follows_the_figures():
    good = table2_discussion(_t2(1.0, 4.0, 2.0, 8.0, 4.0))
    bad = table2_discussion(_t2(5.0, 2.0, 3.0, 4.0, 6.0))
    assert "alpha0-LSTM 1.00 %, below the paper's" in good
    assert "alpha0-LSTM 5.00 %, above the paper's" in bad
    assert "on alpha* the hybrid lowers the LSTM's error (4.00 -> 2.00 %)" in good
    assert "on alpha* the hybrid raises the LSTM's error (2.00 -> 3.00 %)" in bad
    assert "on beta* it lowers it" in good and "on beta* it raises it" in bad
    assert "alpha* 50 / 50 %" in good and "alpha* -50 / -50 %" in bad


def test_table2_offset_sentence_follows_the_bias():
    details = _t2(1.0, 4.0, 2.0, 8.0, 4.0)
    # 4 % of 60.94 mm is 2.44 mm: a 2.3 mm offset is most of it, a 0.2 mm one is not.
    big = {f"{r}-{t}": {"lstm_bias_mm": [2.3, 0.0], "hybrid_bias_mm": [1.0, 0.0], "mean_abs_action_change": 0.01}
           for r in ("alpha1", "beta1") for t in "AB"}
    small = {k: dict(v, lstm_bias_mm=[0.2, 0.0], hybrid_bias_mm=[0.1, 0.0]) for k, v in big.items()}
    assert "the error is mostly a steady offset" in table2_discussion(details, big)
    assert "the error is mostly not a steady offset" in table2_discussion(details, small)


def test_table3_text_follows_the_rate_effect():
    t2 = _t2(1.0, 2.0, 2.0, 5.0, 5.0)
    flat = {k: {"A": _ms(v), "B": _ms(v)} for k, v in {"alpha*-4Hz": 2.01, "beta*-4Hz": 5.0}.items()}
    steep = {k: {"A": _ms(v), "B": _ms(v)} for k, v in {"alpha*-4Hz": 6.0, "beta*-4Hz": 5.0}.items()}
    step = {"A": 0.4, "B": 0.5}
    assert "much less than the paper's" in table3_discussion(t2, flat, step_mm=step)
    assert "more than the paper's" in table3_discussion(t2, steep, step_mm=step)


def _t4(totals, after, jitter_ratio):
    steps = ("100", "200", "300", "350")
    return {
        "details": {s: _ms(t) for s, t in zip(steps, totals)},
        "before_after_switch_mean_pct": {s: {"before": 2.0, "after": a} for s, a in zip(steps, after)},
        "hybrid_alpha1_B": _ms(2.0),
        "action_jitter": {s: {"kinematics": 0.01 * jitter_ratio, "hybrid": 0.01} for s in steps},
    }


def test_table4_text_follows_the_switch_trend_and_the_jitter():
    like_paper = table4_discussion(_t4([8.7, 6.1, 5.1, 3.9], [9.0, 7.0, 6.0, 5.0], 5.0))
    unlike = table4_discussion(_t4([1.4, 1.6, 1.8, 1.9], [1.2, 1.2, 1.3, 1.3], 1.1))
    assert "an earlier switch gives a higher error" in like_paper and "as in the paper" in like_paper
    assert "an earlier switch gives a lower error" in unlike and "the opposite of the paper" in unlike
    assert "an oscillating kinematics controller" in like_paper
    assert "no oscillating kinematics controller" in unlike


@pytest.mark.parametrize("hyb,cc,word,order", [(2.0, 3.0, "beats", "the same"), (7.8, 3.2, "does not beat",
                                                                                     "the opposite")])
def test_sim_text_follows_the_ordering(hyb, cc, word, order):
    text = sim_discussion({"Hybrid": _ms(hyb), "CC": _ms(cc)})
    assert f"the hybrid {word} the CC controller" in text and f"({order} ordering)" in text


def test_sim_text_follows_the_mismatch_trend():
    es = (5e3, 7.5e3, 10e3, 12.5e3, 15e3)
    growing = [{"E_pa": e, "nu": 0.5, "Hybrid": _ms(h), "CC": _ms(3.0)} for e, h in zip(es, (15, 6, 2, 4, 7))]
    flat = [dict(a, Hybrid=_ms(h)) for a, h in zip(growing, (3, 4, 5, 4, 3))]
    base = {"Hybrid": _ms(5.0), "CC": _ms(3.0)}
    assert "error grows with the stiffness mismatch" in sim_discussion({**base, "per_arm": growing})
    assert "error does not grow with the stiffness mismatch" in sim_discussion({**base, "per_arm": flat})


def test_table1_ranking_text():
    paper_order = {"4-10-128-0.1": 1.8, "2-10-128-0.1": 2.1, "4-6-128-0.1": 2.7, "4-10-64-0.1": 2.9,
                   "4-10-128-0.3": 3.2}
    reversed_order = {k: 10 - v for k, v in paper_order.items()}
    early = {k: {"stopped_early": True} for k in paper_order}
    budget = {k: {"stopped_early": False} for k in paper_order}
    same = table1_ranking({k: _ms(v) for k, v in paper_order.items()}, early)
    other = table1_ranking({k: _ms(v) for k, v in reversed_order.items()}, budget)
    assert "(the same order" in same and "5 of 5 configurations stopped early." in same
    assert "(a different order" in other and "used the whole epoch budget" in other


def test_table1_gru_rows_in_the_report_and_their_comparison_follow_the_figures():
    from jaxsoft.cli.reproduce import add_arguments
    from jaxsoft.studies.reproduce import ReproduceConfig
    from jaxsoft.studies.reproduce._report import _section_table1

    cfg = ReproduceConfig.full().with_table1_cells(("lstm", "gru"))
    assert cfg.table1_configs == ReproduceConfig.full().table1_configs + tuple(
        f"gru-{k}" for k in ReproduceConfig.full().table1_configs)
    assert cfg.with_table1_cells(("lstm",)).table1_configs == ReproduceConfig.full().table1_configs
    assert ReproduceConfig.full().hash() == ReproduceConfig.full().with_table1_cells(("lstm",)).hash()
    lstm = {"4-10-128-0.1": 1.0, "2-10-128-0.1": 2.0}
    better = {**{k: _ms(v) for k, v in lstm.items()}, **{f"gru-{k}": _ms(v - 0.5) for k, v in lstm.items()}}
    worse = {**{k: _ms(v) for k, v in lstm.items()}, "gru-4-10-128-0.1": _ms(1.5), "gru-2-10-128-0.1": _ms(1.9)}
    assert "lower test error in 2 of 2 configurations" in table1_gru_comparison(better)
    assert "from -0.50 to -0.50 points" in table1_gru_comparison(better)
    assert "lower test error in 1 of 2 configurations (2-10-128-0.1)" in table1_gru_comparison(worse)
    assert table1_gru_comparison({k: _ms(v) for k, v in lstm.items()}) == ""
    details = {k: {"best_epoch": 1, "epochs_run": 1, "stopped_early": False} for k in better}
    md = "\n".join(_section_table1({"table1": {"table": better, "details": details, "n_samples": 100}}, cfg))
    assert "| gru-4-10-128-0.1 | 0.50 +- 1.00 | - |" in md and "lower test error in 2 of 2" in md
    import argparse

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert parser.parse_args([]).table1_cells == "lstm"


def test_reproduce_bad_table1_cells_is_one_line_and_exit_2(tmp_path, capsys):
    from jaxsoft.cli import main

    assert main(["reproduce", "--no-xla-cache", "--table1-cells", "lstm,rnn", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--table1-cells must list lstm and/or gru, got 'lstm,rnn'" in err


def test_side_by_side_lines_follow_the_figures():
    from jaxsoft.studies.reproduce._discussion import rate_effect, switch_trend

    t2 = _t2(1.0, 2.0, 2.0, 5.0, 5.0)
    flat = {"alpha*-4Hz": {"A": _ms(2.0), "B": _ms(2.0)}}
    steep = {"alpha*-4Hz": {"A": _ms(5.0), "B": _ms(2.0)}}
    assert "much less than the paper's" in rate_effect(t2, flat)
    assert "more than the paper's" in rate_effect(t2, steep)
    assert "raises the error" in switch_trend(_t4([8.7, 6.1, 5.1, 3.9], [1, 1, 1, 1], 1.0))
    assert "as in the paper" in switch_trend(_t4([8.7, 6.1, 5.1, 3.9], [1, 1, 1, 1], 1.0))
    assert "lowers the error" in switch_trend(_t4([1.4, 1.6, 1.8, 1.9], [1, 1, 1, 1], 1.0))
    assert "unlike the paper" in switch_trend(_t4([1.4, 1.6, 1.8, 1.9], [1, 1, 1, 1], 1.0))


def test_side_by_side_data_puts_each_model_beside_the_paper_and_words_each_from_its_own_figures():
    """results.json's ``side_by_side`` (and the report's section drawn from it): a column per plant model and
    the paper's; each model's Table 4 sentence follows its own trend, whatever the other model's."""
    from jaxsoft.studies.reproduce._report import side_by_side

    def stages(alpha0, t4_totals):
        return {"table2": {"details": _t2(alpha0, 2.0, 2.0, 5.0, 5.0)},
                "table3": {"details": {"alpha*-4Hz": {"A": _ms(2.0), "B": _ms(2.0)}}},
                "table4": _t4(t4_totals, [1, 1, 1, 1], 1.0),
                "fig5b": {"alpha_vs_alpha0_mm": 1.4, "beta_vs_alpha0_mm": 5.1}}

    by_model = {"line": stages(1.25, [8.7, 6.1, 5.1, 3.9]), "quasi_static": stages(0.5, [1.4, 1.6, 1.8, 1.9])}
    data = side_by_side(by_model, ["line", "quasi_static", "memory"])  # a model that did not run is left out
    assert data["models"] == ["line", "quasi_static"]
    t2 = data["tables"]["table2"]
    assert t2["columns"] == ["row", "A (line)", "A (quasi_static)", "A (paper)", "B (line)", "B (quasi_static)",
                             "B (paper)"]
    assert t2["rows"][0] == ["alpha0-LSTM", "1.2 +- 1.0", "0.5 +- 1.0", "3.4 +- 2.7", "1.2 +- 1.0", "0.5 +- 1.0",
                             "3.3 +- 1.8"]
    assert data["tables"]["table4"]["rows"][0] == ["100", "8.7 +- 1.0", "1.4 +- 1.0", "8.7 +- 7.5"]
    assert data["tables"]["fig5b"]["rows"][1] == ["alpha0 vs beta*", "5.10", "5.10", "5.21"]
    assert "table1" not in data["tables"]  # no model ran Table 1
    assert "raises the error" in data["sentences"]["table4"]["line"]
    assert "lowers the error" in data["sentences"]["table4"]["quasi_static"]
    assert set(data["sentences"]["table3"]) == {"line", "quasi_static"}
    # _t2 gives the hybrid the LSTM's error: it lowers it nowhere, and the sentence says so
    assert "lowers the LSTM's error in 0 of 4" in data["sentences"]["table2"]["line"]


def test_hybrid_effect_follows_the_figures():
    from jaxsoft.studies.reproduce._discussion import hybrid_effect

    helps = hybrid_effect(_t2(1.0, 2.0, 1.5, 5.0, 4.0))
    assert "on alpha* and beta* on both trajectories, as in the paper" in helps
    assert "alpha* 25 / 25 % (paper 23 / 24 %)" in helps and "beta* 20 / 20 % (paper 37 / 40 %)" in helps
    hurts = hybrid_effect(_t2(1.0, 2.0, 2.5, 5.0, 4.0))
    assert "in 2 of 4 group-trajectory pairs, the paper's in all 4" in hurts and "alpha* -25 / -25 %" in hurts


def test_beyond_section_and_json_from_recorded_study_outputs():
    """The report's "beyond the paper" part and results.json's ``beyond`` from the studies' recorded outputs
    (benchmarks/results/adaptive, benchmarks/results/controllers/controllers_study.json); and the quick
    run's "not run" records."""
    import json
    from pathlib import Path

    from jaxsoft.studies.reproduce._report import _beyond_json, _section_beyond

    results = Path(__file__).resolve().parents[2] / "benchmarks" / "results"
    ad = json.loads((results / "adaptive" / "mid64_frozen_eval.json").read_text())
    ct = json.loads((results / "controllers" / "controllers_study.json").read_text())
    stages = {"controllers": {"available": True, **ct}, "adapt": {"available": True, **ad}}
    md = "\n".join(_section_beyond(stages))
    assert "# Beyond the paper" in md and "| Hybrid GRU+K |" in md and "hindsight oracle" in md
    js = _beyond_json(stages)
    assert js["adaptive"]["adaptive"]["mean"] == ad["adaptive"]["mean"]
    assert js["adaptive"]["oracle"]["mean"] == ad["oracle"]["mean"]
    assert js["controllers"]["plants"] == ct["plants"] and js["controllers"]["plant_models"] == ct["plant_models"]
    skipped = {"controllers": {"available": False, "reason": "not run in --quick"}}
    assert "Not run: not run in --quick." in "\n".join(_section_beyond(skipped))
    assert _beyond_json(skipped) == {"controllers": {"available": False, "reason": "not run in --quick"}}


def test_beyond_controllers_joins_every_plant_models_stage():
    """``jaxsoft reproduce`` runs the controllers stage once per plant model (each one model's study);
    results.json's ``beyond.controllers`` and the report join them: one table per model, main model first;
    a model whose stage did not run is named."""
    import json
    from pathlib import Path

    from jaxsoft.studies.reproduce._report import _beyond_json, _section_beyond

    ct = json.loads((Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "controllers"
                     / "controllers_study.json").read_text())
    models = ct["plant_models"]
    assert len(models) == 2
    by_model = {m: {"controllers": {"available": True, **ct, "plant_models": [m], "plants": {m: ct["plants"][m]}}}
                for m in models}
    js = _beyond_json(by_model[models[0]], by_model)["controllers"]
    assert js["plant_models"] == models and js["plants"] == ct["plants"] and "not_run" not in js
    md = "\n".join(_section_beyond(by_model[models[0]], by_model))
    assert md.count("### The table on ") == 2 and md.index(f"## Plant model: {models[0]}") < md.index(
        f"## Plant model: {models[1]}")
    assert f"## {models[0]} vs {models[1]}" in md
    partial = {models[0]: by_model[models[0]], models[1]: {}}
    js = _beyond_json(partial[models[0]], partial)["controllers"]
    assert js["plant_models"] == models[:1] and js["not_run"] == {models[1]: "its stage did not run"}
    assert f"Plant model {models[1]}: no controllers table (its stage did not run)." in "\n".join(_section_beyond(partial[models[0]], partial))


def _rod_stage(hybrid, cc, adaptive, base, mid):
    arms = [{"E_pa": 10e3, "nu": 0.5, "Hybrid": _ms(hybrid), "CC": _ms(cc), "Adaptive": _ms(adaptive)}]
    study = {"Hybrid": _ms(hybrid), "CC": _ms(cc), "Adaptive": _ms(adaptive), "per_arm": arms,
             "paper": {"Hybrid": _ms(2.8, 3.4), "CC": _ms(3.0, 3.9)},
             "config": {"plant": "ElasticaArm(n_elements=30)", "n_trials": 3, "n_steps": 80, "n_data": 1000,
                        "cc": {"integral_gain_per_max_torque": 0.1}}}
    row = {"E_pa": 10e3, "nu": 0.5, "analytic_base": base, "analytic_midpoint": mid, "analytic_base_gain_matched": base,
           "analytic_midpoint_gain_matched": mid, "fitted": 0.5, "fitted_damping_rate": 2.84}
    summary = {k: {"mean": row[k], "max": row[k]} for k in ("analytic_base", "analytic_midpoint", "analytic_base_gain_matched",
                                                          "analytic_midpoint_gain_matched", "fitted")}
    fidelity = {"per_arm": [row], "summary": summary, "config": {"definition": "RMS", "rod_damping_rate": 2.8},
                "fitted_damping_rate": {"median": 2.84, "min": 2.77, "max": 3.14}}
    return {"available": True, "study": study, "fidelity": fidelity}


def test_rod_study_sentences_follow_the_figures():
    from jaxsoft.studies._elastica_report import fidelity_sentences, study_sentences

    worse = " ".join(study_sentences(_rod_stage(12.6, 3.6, 3.7, 3.3, 2.0)["study"]))
    better = " ".join(study_sentences(_rod_stage(2.5, 3.6, 2.0, 3.3, 2.0)["study"]))
    assert "is above the CC controller's" in worse and "the opposite order" in worse
    assert "is below the CC controller's" in better and "the same order" in better
    assert "Hybrid: 12.60 % here, higher than the paper's 2.8 %" in worse
    assert "Hybrid: 2.50 % here, lower than the paper's 2.8 %" in better
    assert "(3.70 %) is below the fixed w = 0.1 hybrid (12.60 %)" in worse
    assert "(2.00 %) is below" in better and "above the fixed" not in better
    assert "segments' midpoints are closer" in " ".join(fidelity_sentences(_rod_stage(1, 1, 1, 3.3, 0.6)["fidelity"]))
    assert "segments' bases are closer" in " ".join(fidelity_sentences(_rod_stage(1, 1, 1, 0.6, 3.3)["fidelity"]))


def test_reproduce_report_and_json_carry_the_rod_study():
    from jaxsoft.studies.reproduce._report import _elastica_json, _section_elastica

    stage = _rod_stage(12.6, 3.6, 3.7, 3.3, 2.0)
    text = "\n".join(_section_elastica({"elastica_study": stage}))
    assert "## Simulation study on PyElastica rods" in text and "### The PRB arm against the rod" in text
    assert "| Hybrid | 12.60 +- 1.00 | 2.80 +- 3.40 |" in text
    js = _elastica_json(stage)
    assert js["available"] and js["Hybrid"] == {"mean": 12.6, "std": 1.0} and js["fidelity"]["fitted_damping_rate"]["median"] == 2.84
    missing = {"available": False, "reason": 'PyElastica is not installed: pip install "jaxsoft[elastica]"'}
    assert _elastica_json(missing) == missing
    assert "Not run: PyElastica is not installed" in "\n".join(_section_elastica({"elastica_study": missing}))
