"""Deviation diagnosis (issue 11): labels, the calibrated model, persistence, CLI, accuracy."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rcbht.cli import main
from rcbht.diagnosis import (
    DEVIATION_TYPES,
    FORMAT_VERSION,
    DeviationDiagnoser,
    DeviationLabel,
    DiagnosisError,
    cross_validate,
    parse_deviation_name,
    read_labels_csv,
)


def test_parse_deviation_names():
    assert parse_deviation_name("SIME__XX+x0.0075-y0.005+r0.2618") == DeviationLabel(
        0.0075, -0.005, 0.2618)
    assert parse_deviation_name("XX-r0.4793") == DeviationLabel(0.0, 0.0, -0.4793)
    # the 2013 names: -z0.005 is not a y offset; the simulator suffixes are not offsets
    assert parse_deviation_name("FC005b+x0.0075-z0.005-NVARFP-10-fc-0.531") == DeviationLabel(
        0.0075, 0.0, 0.0)
    assert parse_deviation_name("SIME__XX+x0.0075__FC002+x0.0075") == DeviationLabel(0.0075)
    assert parse_deviation_name("FC086_YxYall-y0.0085+0.08725") == DeviationLabel(
        0.0, -0.0085, 0.08725)
    assert parse_deviation_name("SIME__XX") is None
    assert parse_deviation_name("prelimTest078-NVARFP-3.5-S") is None


def test_dominant_type_is_relative_to_the_generator_ranges():
    lb = DeviationLabel(0.0075, 0.0, 0.2618)  # 0.375 of x's range, 0.52 of yaw's
    assert lb.dominant_type == "yaw" and lb.sign == 1 and lb.magnitude == 0.2618
    lb = DeviationLabel(0.0, -0.008, 0.1)
    assert lb.dominant_type == "y" and lb.sign == -1 and math.isclose(lb.magnitude, 0.008)
    assert DeviationLabel().dominant_type is None


def _synthetic(n_per: int = 20, seed: int = 0):
    """Feature rows where each deviation type drives its own feature, sign = feature sign."""
    rng = np.random.default_rng(seed)
    names = [f"f{i}" for i in range(8)]
    X, labels = [], []
    for k, kind in enumerate(DEVIATION_TYPES):
        for i in range(n_per):
            sign = 1 if i % 2 else -1
            mag = rng.uniform(0.3, 1.0)
            x = rng.normal(0, 0.05, len(names))
            x[k] = 1.0  # which type
            x[3] = sign  # which sign
            x[4] = mag  # how far
            comp = {"x": 0.0, "y": 0.0, "yaw": 0.0}
            comp[kind] = sign * mag * {"x": 0.02, "y": 0.01, "yaw": 0.5}[kind]
            labels.append(DeviationLabel(comp["x"], comp["y"], comp["yaw"]))
            X.append(x)
    return np.asarray(X), labels, names


def test_fit_predict_and_calibrated_probabilities():
    X, labels, names = _synthetic()
    model = DeviationDiagnoser(C=1.0).fit(X, labels, names=names)
    pred = model.predict(X)
    acc = np.mean([p == lb.dominant_type for p, lb in zip(pred, labels, strict=True)])
    assert acc >= 0.95
    p = model.predict_proba(X)
    assert p.shape == (len(labels), 3) and np.allclose(p.sum(axis=1), 1.0)
    assert model.model_["temperature"] > 0
    d = model.diagnose_vector(X[5], "t5")
    assert d.type == labels[5].dominant_type and d.sign == labels[5].sign
    assert d.magnitude_sigma > 0 and d.unit == "m"
    assert len(d.contributions) == 5 and all(n in names for n, _ in d.contributions)
    js = d.to_json()
    assert set(js) >= {"type", "sign", "magnitude", "probability", "magnitude_sigma"}
    assert set(js["probability"]) == set(DEVIATION_TYPES)


def test_grouped_cross_validation_on_separable_data():
    X, labels, names = _synthetic()
    r = cross_validate(X, labels, [f"g{i // 2}" for i in range(len(labels))], 3, 0, names,
                       C=1.0, cv_folds=3)
    assert r["all"]["type_accuracy"] >= 0.9
    assert r["all"]["sign_accuracy"] >= 0.95
    assert r["all"]["median_abs_error"]["yaw"] < 0.25


def test_json_round_trip_gives_identical_predictions(tmp_path):
    X, labels, names = _synthetic()
    model = DeviationDiagnoser(C=1.0).fit(X, labels, names=names)
    path = model.save(tmp_path / "m.json")
    data = json.loads(path.read_text())
    assert data["format_version"] == FORMAT_VERSION
    back = DeviationDiagnoser.load(path)
    assert np.array_equal(back.predict_proba(X), model.predict_proba(X))
    assert back.diagnose_vector(X[0]).to_json() == model.diagnose_vector(X[0]).to_json()
    data["format_version"] = 99
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(DiagnosisError, match="format_version"):
        DeviationDiagnoser.load(tmp_path / "bad.json")


def test_fit_rejects_zero_deviation_and_wrong_width():
    X, labels, names = _synthetic(5)
    with pytest.raises(DiagnosisError, match="non-zero"):
        DeviationDiagnoser().fit(X, [DeviationLabel()] + labels[1:], names=names)
    model = DeviationDiagnoser().fit(X, labels, names=names)
    with pytest.raises(DiagnosisError, match="features"):
        model.diagnose_vector(X[0, :-1])


def test_labels_csv_errors_name_file_and_line(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("trial_id,dx,dy,dyaw\na,0.01,,\nb,zz,,\n")
    with pytest.raises(DiagnosisError, match=r"m\.csv:3:"):
        read_labels_csv(p)
    p.write_text("trial_id,dx\na,0.01\n")
    with pytest.raises(DiagnosisError, match=r"m\.csv:1: missing column\(s\) dy, dyaw"):
        read_labels_csv(p)


SMALL = ("SIME__XX+r0.4056", "SIME__XX+r0.4443", "SIME__XX-r0.4793", "SIME__XX+x0.0089",
         "SIME__XX+x0.0100", "SIME__XX+x0.0115", "SIME__XX-y0.0085", "SIME__XX-y0.0092",
         "SIME__XX+y0.0075", "SIME__XX")


def test_cli_train_and_diagnose_on_shared_trials(shared_data, tmp_path, capsys):
    root = shared_data / "hiro_sim"
    dirs = [str(root / n) for n in SMALL]
    out = tmp_path / "diag.json"
    assert main(["diagnose-train", *dirs, "--out", str(out), "--cv", "0", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_trials"] == 9 and summary["skipped"] == 1  # XX has no deviation
    assert main(["diagnose", dirs[0], "--model", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["type"] in DEVIATION_TYPES and d["sign"] in (1, -1)
    assert math.isclose(sum(d["probability"].values()), 1.0, abs_tol=1e-5)
    assert d["magnitude"] >= 0 and d["magnitude_sigma"] > 0


def test_cli_bad_model_is_exit_2(shared_data, tmp_path, capsys):
    bad = tmp_path / "m.json"
    bad.write_text('{"format": "other"}')
    trial = str(shared_data / "hiro_sim" / SMALL[0])
    assert main(["diagnose", trial, "--model", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "m.json" in err and len(err.strip().splitlines()) == 1
    assert main(["diagnose-train", trial, "--out", str(tmp_path / "x.json")]) == 2
    assert not (tmp_path / "x.json").exists()


@pytest.mark.slow
def test_accuracy_floor_on_the_authors_error_trials(shared_data, tmp_path, capsys):
    """Grouped 5-fold CV on the trustworthy SIME trials. The issue's targets (type >= 0.90,
    sign >= 0.95) are NOT reached on this set (docs/accuracy.md, issue 11 section); this
    guards the measured level (type 0.708, sign 0.905) against regressions: chance is ~0.37."""
    root = shared_data / "hiro_sim"
    out = tmp_path / "sime.json"
    assert main(["diagnose-train", str(root), "--labels", str(root / "manifest.csv"),
                 "--exclude-untrusted", "--out", str(out), "--json"]) == 0
    cv = json.loads(capsys.readouterr().out)["cross_validation"]["all"]
    assert cv["n"] >= 80
    assert cv["type_accuracy"] >= 0.65
    assert cv["sign_accuracy"] >= 0.85
