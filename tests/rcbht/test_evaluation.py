"""rcbht.evaluation: metrics by hand, labels, baselines, the training pick, a small end-to-end
evaluation over synthetic oracle-format trials, and the CLI's error path."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from rcbht.cli import main
from rcbht.evaluation import (
    EvalTrial,
    EvaluationError,
    TrialLabel,
    confusion,
    evaluate,
    metrics,
    original_rule_verdict,
    pick_training,
    plot_confusion,
    read_labels,
    report_markdown,
)

AXES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


def test_metrics_by_hand():
    y = [True, True, True, False, False]
    p = [True, False, True, False, True]
    assert confusion(y, p) == {"tp": 2, "fn": 1, "tn": 1, "fp": 1}
    m = metrics(y, p)
    assert m["accuracy"] == pytest.approx(3 / 5)
    assert m["balanced_accuracy"] == pytest.approx((2 / 3 + 1 / 2) / 2)
    one_class = metrics([True, True], [True, False])
    assert one_class["balanced_accuracy"] == 0.5 and one_class["tnr"] is None


def test_read_labels_errors_name_file_and_line(tmp_path):
    good = tmp_path / "m.csv"
    good.write_text("trial_id,label,source,failed_state\na,success,S,\nb,failure,E,2 Rotation\n")
    labels = read_labels([good])
    assert labels["a"].success and labels["b"].failed_state == "Rotation"
    bad = tmp_path / "bad.csv"
    bad.write_text("trial_id,label\na,maybe\n")
    with pytest.raises(EvaluationError, match=r"bad.csv:2"):
        read_labels([bad])


def test_pick_training_is_deterministic_and_needs_four_times():
    def tt(i, ok, n):
        return EvalTrial(f"t{i}", Path(f"t{i}"), TrialLabel(f"t{i}", ok, "S"), n, 5.0)

    trials = [tt(3, True, 4), tt(1, True, 4), tt(2, True, 2), tt(4, False, 2), tt(5, False, 4)]
    picked = pick_training(trials, 2, 1)
    assert [t.trial_id for t in picked[:2]] == ["t1", "t3"]
    assert len(picked) == 3 and not picked[2].label.success
    assert [t.trial_id for t in pick_training(trials[::-1], 2, 1)] == \
        [t.trial_id for t in picked]


def _write_trial(root: Path, name: str, times, t_end: float, ct: bool, hlb_all4: bool):
    """A trial folder in the authors' layout with an oracle LLB dump (rcbht_octave)."""
    d = root / name
    fp = d / "rcbht_octave" / "full_precision"
    fp.mkdir(parents=True)
    t = np.arange(0, t_end + 1e-9, 0.005)
    (d / "R_Torques.dat").write_text("".join(f"{x:g}\t0 \t0 \t0 \t0 \t0 \t0 \t\n" for x in t))
    (d / "R_State.dat").write_text("\n".join(f"{x:g}" for x in times) + "\n")
    (fp / "state.csv").write_text("time\n" + "\n".join(f"{x:g}" for x in [*times, t_end]))
    rows = ["axis,stage,row," + ",".join(f"c{i}" for i in range(17))]
    for axis in AXES:
        seq = [(1, 0.0, t_end)]
        if ct and axis in ("Fx", "My") and len(times) > 2:
            seq = [(1, 0.0, times[2]), (2, times[2], times[2] + 0.3), (1, times[2] + 0.3, t_end)]
        for r, (lab, a, b) in enumerate(seq, 1):
            m = 0.5 * (a + b)
            vals = [lab] + [0] * 11 + [a, m, m, b, m]
            rows.append(f"{axis},pass5,{r}," + ",".join(f"{v:g}" for v in vals))
    with gzip.open(fp / "llbs.csv.gz", "wt") as fh:
        fh.write("\n".join(rows) + "\n")
    (d / "rcbht_octave" / "result.json").write_text(json.dumps(
        {"status": "ok", "verdict_success_all4": hlb_all4}))
    return d


@pytest.fixture
def split(tmp_path):
    root = tmp_path / "split"
    root.mkdir()
    lines = ["trial_id,label,source,failed_state"]
    for i in range(6):
        _write_trial(root, f"S{i}", (0.0, 1.0, 2.0, 2.5), 3.5, True, i % 2 == 0)
        lines.append(f"S{i},success,SUCC,")
    _write_trial(root, "S_short", (0.0, 1.0), 3.5, True, False)  # success logged with 2 times
    lines.append("S_short,success,SUCC,")
    for i in range(3):
        _write_trial(root, f"F{i}", (0.0, 1.0), 1.8, True, False)
        lines.append(f"F{i},failure,FAIL,2 Rotation")
    _write_trial(root, "F_full", (0.0, 1.0, 2.0, 2.5), 3.5, False, False)  # failure with 4
    lines.append("F_full,failure,FAIL,")
    (root / "manifest.csv").write_text("\n".join(lines) + "\n")
    return root


def test_original_rule_verdict_from_result_json(split):
    assert original_rule_verdict(split / "S0") is True
    assert original_rule_verdict(split / "S1") is False


def test_end_to_end_evaluation(split, tmp_path):
    labels = read_labels([split / "manifest.csv"])
    dirs = sorted(p for p in split.iterdir() if p.is_dir())
    rep = evaluate(dirs, dirs, labels, ["rcbht-2016", "paper-2012"], n_train_successes=3,
                   n_train_failures=0, llb_source="octave")
    assert rep.train == ["S0", "S1", "S2"]
    assert {t.trial_id for t in rep.test} == {"S3", "S4", "S5", "S_short", "F0", "F1", "F2",
                                              "F_full"}
    four = rep.methods["state_file_four_times"]
    assert four["overall"]["confusion"] == {"tp": 3, "fn": 1, "tn": 3, "fp": 1}
    assert four["misleading"]["n"] == 2 and four["misleading"]["accuracy"] == 0.0
    m = rep.methods["pRCBHT rcbht-2016"]
    for t in ("F0", "F1", "F2"):
        assert m["verdicts"][t] is False  # never reach Snap
    assert m["failed_state_agreement"]["n"] == 3
    assert set(m["per_source"]) == {"SUCC", "FAIL"}
    md = report_markdown(rep)
    assert "| pRCBHT rcbht-2016 |" in md and "state_file_at_least_four" in md
    png = plot_confusion(rep, tmp_path / "c.png")
    assert png.stat().st_size > 1000


def test_cli_evaluate_and_train_verify(split, tmp_path, capsys):
    out = tmp_path / "ev"
    rc = main(["evaluate", "--train", str(split), "--test", str(split), "--train-successes", "3",
               "--train-failures", "1", "--llb-source", "octave", "--out", str(out),
               "--profile", "rcbht-2016", "cv"])
    assert rc == 0
    assert (out / "report.md").is_file() and (out / "confusion.png").is_file()
    assert "pRCBHT cv" in (out / "report.md").read_text()
    model = tmp_path / "m.json"
    assert main(["train", str(split), "--successes", "3", "--llb-source", "octave",
                 "--out", str(model)]) == 0
    capsys.readouterr()
    assert main(["verify", str(split / "F0"), "--model", str(model), "--llb-source", "octave",
                 "--json"]) == 0
    v = json.loads(capsys.readouterr().out)
    assert v["trial"] == "F0" and v["verdict"] == "failure"
    assert v["beliefs"]["Mating"]["status"] == "unreached"
    # bad input: exit 2, one line naming the file, nothing written
    bad = tmp_path / "bad.csv"
    bad.write_text("trial_id,label\nS0,maybe\n")
    rc = main(["evaluate", "--train", str(split), "--test", str(split), "--labels", str(bad),
               "--out", str(tmp_path / "none")])
    assert rc == 2 and not (tmp_path / "none").exists()
    assert "bad.csv:2" in capsys.readouterr().err
