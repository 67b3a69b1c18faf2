"""`madrep eval mad` / evaluate_mad: report keys and values, plots, mismatched observation spaces."""
import json

import numpy as np
import pytest

from madrep.cli import main
from madrep.envs.grid_walks import grid_random_walks
from madrep.envs import make
from madrep.errors import RunDirError
from madrep.eval.mad import MadEvalConfig, evaluate_mad
from madrep.tables import format_table
from madrep.metrics import asymmetry, mad_metrics
from madrep.train import EmbeddingConfig, train_embedding

ENV = "madrep/OneWayMaze-v0"
KW = {"random_start": True, "goal": None, "max_steps": 100}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    env = make(ENV, **KW).unwrapped
    ds = grid_random_walks(env, 100, seed=0)
    out = tmp_path_factory.mktemp("evalmad") / "run"
    train_embedding(ds, out, EmbeddingConfig(steps=200, eval_every=200), progress=False)
    return out, ds


def test_metrics_on_known_values():
    true = np.array([[0, 1, 2], [1, 0, np.inf], [2, 1, 0]], float)
    m = mad_metrics(2 * true, true)
    assert m["pearson"] == pytest.approx(1.0) and m["spearman"] == pytest.approx(1.0)
    assert m["ratio_cv"] == pytest.approx(0.0) and m["n_pairs"] == 5
    assert m["mse"] == pytest.approx(np.mean([1, 4, 1, 4, 1])) and m["max_abs_error"] == pytest.approx(2.0)
    assert asymmetry(true, np.isfinite(true)) == pytest.approx(0.0)
    d = np.array([[0, 1.0], [3.0, 0]])
    assert asymmetry(d) == pytest.approx(2.0 / 2.0)


def test_evaluate_mad_report_and_plots(run, tmp_path):
    out, ds = run
    m = evaluate_mad(out, ENV, KW, plots=tmp_path / "plots")
    for k in ("pearson", "spearman", "ratio_cv", "mse", "mean_abs_error", "max_abs_error", "upper_bound_violation_rate",
              "asymmetry_pred", "asymmetry_true", "n_pairs"):
        assert isinstance(m[k], (int, float)), k
    assert m["pearson"] > 0.9 and m["n_pairs"] > 1000
    assert m["asymmetry_true"] > 0.05 and m["asymmetry_pred"] > 0.5 * m["asymmetry_true"]  # one-way doors
    assert 0.0 <= m["upper_bound_violation_rate"] < 0.2
    for name in ("scatter.png", "heatmap.png", "projection.png"):
        data = (tmp_path / "plots" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    # held-out pairs from a given dataset instead of a fresh rollout
    m2 = evaluate_mad(out, ENV, KW, MadEvalConfig(pairs=5000), dataset=ds)
    assert m2["n_holdout_pairs"] == 5000 and m2["pearson"] == pytest.approx(m["pearson"])


def test_cli_report_table_and_mismatch(run, tmp_path, capsys):
    out, ds = run
    rep = tmp_path / "r.json"
    assert main(["eval", "mad", str(out), "--env", ENV, "--env-kwargs", json.dumps(KW), "--report", str(rep), "--pairs", "2000"]) == 0
    table = capsys.readouterr().out
    lines = table.strip().splitlines()
    assert lines[2].startswith("pearson") and len({len(l) for l in lines[2:]}) == 1  # aligned columns
    r = json.loads(rep.read_text())
    assert set(r) >= {"pearson", "spearman", "ratio_cv", "mse", "mean_abs_error", "max_abs_error", "upper_bound_violation_rate",
                      "asymmetry_pred", "asymmetry_true", "n_pairs"}
    assert all(not isinstance(v, (dict, list)) for v in r.values())  # flat
    # an env with another observation space (3-D observations) -> exit 2, one line
    assert main(["eval", "mad", str(out), "--env", "madrep/KeyDoorGridWorld-v0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "shape" in err
    with pytest.raises(RunDirError):
        evaluate_mad(tmp_path / "nope", ENV, KW)


def test_format_table_aligns():
    t = format_table([("a", 1.23456), ("long_name", 10)], header=("metric", "value"))
    assert len({len(l) for l in t.splitlines()}) == 1


def test_table_numbers_never_in_exponent_form_when_large():
    from madrep.tables import fmt_value

    assert [fmt_value(v) for v in (400000.0, 13398.4, 1234.56, 0.123456, 2.5e-7, -20000.0)] == \
        ["400000", "13398", "1235", "0.1235", "2.5e-07", "-20000"]


def test_ratio_cv_parts_by_hand():
    """Truths 1, 1, 2, 2 with ratios 1.2, 1.0, 0.9, 0.9: mean ratio 1.0; per distance 1.1 and 0.9, so the trend is
    0.1 and the within part the spread 0.1, 0, 0, 0 around them (std 0.0433); trend² + within² = ratio CV²."""
    from madrep.metrics import ratio_cv_parts

    true = np.array([1.0, 1.0, 2.0, 2.0, np.inf, 0.0])  # the unreachable pair and the diagonal are left out
    pred = np.array([1.2, 1.0, 1.8, 1.8, 5.0, 0.0])
    parts = ratio_cv_parts(pred, true)
    assert parts["ratio_cv_trend"] == pytest.approx(0.1)
    assert parts["ratio_cv_within"] == pytest.approx(np.std([0.1, -0.1, 0.0, 0.0]))
    cv = mad_metrics(pred, true)["ratio_cv"]
    assert parts["ratio_cv_trend"] ** 2 + parts["ratio_cv_within"] ** 2 == pytest.approx(cv**2)
    # a distance that is the truth times a constant has neither part
    assert ratio_cv_parts(3 * true[:4], true[:4]) == pytest.approx({"ratio_cv_trend": 0.0, "ratio_cv_within": 0.0})
