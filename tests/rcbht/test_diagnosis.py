"""Deviation diagnosis (issue 11): labels, the calibrated model, persistence, CLI, accuracy."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rcbht.cli import main
from rcbht.diagnosis import (
    ALPHA_GRID,
    DEVIATION_TYPES,
    FORMAT_VERSION,
    DeviationDiagnoser,
    DeviationLabel,
    DiagnosisError,
    DiagnosisInput,
    SignatureSpec,
    cross_validate,
    fit_temperature,
    parse_deviation_name,
    read_labels_csv,
    robust_sigma,
    sign_probability,
    type_probabilities,
    wrench_signature,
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


_MIX = np.random.default_rng(7).normal(size=(8, 3))


def _synthetic(n_per: int = 20, seed: int = 0):
    """Feature rows linear in the normalised offsets (as the wrench signature is to first
    order) plus noise; single-component deviations of both signs."""
    rng = np.random.default_rng(seed)
    names = [f"f{i}" for i in range(8)]
    scales = np.array([0.02, 0.01, 0.5])
    X, labels = [], []
    for k in range(len(DEVIATION_TYPES)):
        for i in range(n_per):
            y = np.zeros(3)
            y[k] = (1 if i % 2 else -1) * rng.uniform(0.2, 1.0)
            X.append(_MIX @ y + rng.normal(0, 0.03, len(names)))
            labels.append(DeviationLabel(*(y * scales)))
    return np.asarray(X), labels, names


def test_fit_predict_and_calibrated_probabilities():
    X, labels, names = _synthetic()
    model = DeviationDiagnoser().fit(X, labels, names=names)
    pred = model.predict(X)
    acc = np.mean([p == lb.dominant_type for p, lb in zip(pred, labels, strict=True)])
    assert acc >= 0.95
    p = model.predict_proba(X)
    assert p.shape == (len(labels), 3) and np.allclose(p.sum(axis=1), 1.0)
    assert model.model_["temperature"] > 0 and model.model_["alpha"] in ALPHA_GRID
    d = model.diagnose_vector(X[5], "t5")
    assert d.type == labels[5].dominant_type and d.sign == labels[5].sign
    assert d.magnitude_sigma > 0 and d.unit == "m"
    assert math.isclose(d.magnitude, labels[5].magnitude, rel_tol=0.2)
    assert len(d.contributions) == 5 and all(n in names for n, _ in d.contributions)
    js = d.to_json()
    assert set(js) >= {"type", "sign", "magnitude", "probability", "magnitude_sigma",
                       "estimate", "estimate_sigma", "confidence", "deviation"}
    assert set(js["probability"]) == set(DEVIATION_TYPES)
    assert set(js["estimate"]) == {"dx_m", "dy_m", "dyaw_rad"}


def test_type_and_sign_probabilities():
    p = type_probabilities(np.array([[0.8, 0.0, 0.05], [0.0, -0.6, 0.1]]), 0.1)
    assert np.allclose(p.sum(axis=1), 1.0)
    assert p[0, 0] > 0.99 and p[1, 1] > 0.99  # the sign does not matter for the type
    p = type_probabilities(np.array([[0.5, -0.5, 0.0]]), 0.1)
    assert math.isclose(p[0, 0], p[0, 1]) and p[0, 2] < p[0, 0]
    sharp, wide = (type_probabilities(np.array([[0.4, 0.2, 0.0]]), t)[0, 0] for t in (0.05, 1))
    assert sharp > wide > 1 / 3
    assert math.isclose(sign_probability(0.0, 0.1), 0.5)
    assert sign_probability(0.3, 0.1) > 0.99 and sign_probability(-0.3, 0.1) > 0.99
    # the temperature fitted on separable estimates is small, on random ones large
    rng = np.random.default_rng(0)
    y = rng.integers(0, 3, 300)
    est = np.eye(3)[y] * 0.5 + rng.normal(0, 0.05, (300, 3))
    assert fit_temperature(est, y) < 0.1
    assert fit_temperature(rng.normal(0, 0.3, (300, 3)), y) > 1.0
    # robust sigma ignores a few wild residuals
    r = np.concatenate([rng.normal(0, 0.1, (200, 3)), np.full((5, 3), 50.0)])
    assert np.all(np.abs(robust_sigma(r) - 0.1) < 0.03)
    # per component over the trials of that dominant type when there are enough
    r[:100, 0] *= 10.0
    y = np.r_[np.zeros(100, int), np.ones(105, int)]
    assert robust_sigma(r, y)[0] > 0.7 and abs(robust_sigma(r, y)[1] - 0.1) < 0.03


def _log(delta_fy_n: float = 0.0, contact_at_s: float | None = 3.3, t_end_s: float = 4.0):
    """A 200 Hz log: constant load, Fy ramping by ``delta_fy_n`` over the signature window,
    a 5 N Fz step at ``contact_at_s``."""
    t = np.round(np.arange(0.0, t_end_s + 1e-9, 0.005), 3)
    w = np.zeros((t.size, 6))
    w[:, 0] = 2.0
    w[:, 1] = delta_fy_n * np.clip((t - 2.5) / 2.0, 0.0, 1.0)
    if contact_at_s is not None:
        w[t >= contact_at_s, 2] = 5.0
        w[t >= contact_at_s, 1] += 3.0
    return t, w


def test_wrench_signature_reads_the_free_space_segment_up_to_contact():
    spec = SignatureSpec()
    assert len(spec.feature_names()) == 6 * 20 + 1
    t, w = _log(0.2, contact_at_s=3.3)
    sig = wrench_signature(t, w, 0.0, spec)
    assert sig.readable and math.isclose(sig.contact_s, 3.3)
    f = sig.features[:-1].reshape(20, 6)
    assert np.allclose(f[:, 0], 0.0)  # the constant load is the baseline
    # Fy: bin means of the ramp (0.1 N/s) before contact, then held at the last free value
    assert math.isclose(f[0, 1], 0.1 * 0.0475, rel_tol=1e-6)
    assert np.all(np.diff(f[:8, 1]) > 0) and np.allclose(f[8:, 1], f[7, 1])
    # free space ends 0.05 s before contact: [0.7, 0.8) s is half free, it still counts
    assert np.allclose(f[:, 2], 0.0)  # the contact force never enters
    assert math.isclose(sig.features[-1], 0.8)  # contact delay after the window start
    # the force rising just below the threshold before contact (within contact_guard_s)
    # does not enter: the last free bin is [0.6, 0.7) s, as without the ramp
    ramp = w.copy()
    ramp[(t > 3.26) & (t < 3.3), 0] += 0.4
    assert np.allclose(wrench_signature(t, ramp, 0.0, spec).features, sig.features)
    # the same log later in a longer recording: the same signature
    sig2 = wrench_signature(t + 10.0, w, 10.0, spec)
    assert np.allclose(sig2.features, sig.features)
    # no contact: the delay is what was seen, capped at the window end
    assert math.isclose(wrench_signature(*_log(0.2, None, 3.7), 0.0).features[-1], 1.2)
    assert math.isclose(wrench_signature(*_log(0.2, None, 6.0), 0.0).features[-1], 2.0)
    # ends before the baseline is complete: unreadable
    assert not wrench_signature(*_log(0.2, None, 2.0), 0.0).readable
    with pytest.raises(DiagnosisError, match="step_s"):
        SignatureSpec(step_s=0.0)


def test_diagnose_from_a_log_and_an_unreadable_log():
    rng = np.random.default_rng(3)
    items, labels = [], []
    for i in range(24):
        d = (1 if i % 2 else -1) * rng.uniform(0.002, 0.01)
        t, w = _log(40.0 * d, contact_at_s=3.3 + 20.0 * abs(d))
        w += rng.normal(0, 1e-4, w.shape)
        items.append(DiagnosisInput(f"t{i}", None, t, w, approach_start_s=0.0))
        labels.append(DeviationLabel(0.0, d, 0.0) if i % 3 else DeviationLabel(d, 0.0, 0.0))
    model = DeviationDiagnoser()
    assert not model.needs_taxonomy
    X = np.asarray([model.features(it) for it in items])
    model.fit(X, labels)
    d = model.diagnose(items[1])
    assert d.note is None and d.sign == labels[1].sign
    t, w = _log(0.0, None, 1.0)
    short = model.diagnose(DiagnosisInput("short", None, t, w))
    assert short.note and "ends before" in short.note
    assert short.confidence < 0.5 and short.contributions == []
    assert DeviationDiagnoser(taxonomy=True).needs_taxonomy
    with pytest.raises(DiagnosisError, match="taxonomy=True"):
        DeviationDiagnoser(taxonomy=True).features(items[0])


def test_grouped_cross_validation_on_separable_data():
    X, labels, names = _synthetic()
    r = cross_validate(X, labels, [f"g{i // 2}" for i in range(len(labels))], 3, 0, names,
                       cv_folds=3)
    assert r["all"]["type_accuracy"] >= 0.9
    assert r["all"]["sign_accuracy"] >= 0.95
    assert r["all"]["median_abs_error"]["yaw"] < 0.1
    assert r["all"]["component_sign_accuracy"]["x"] >= 0.95
    assert sum(map(sum, r["all"]["confusion"])) == len(labels)


def test_json_round_trip_gives_identical_predictions(tmp_path):
    X, labels, names = _synthetic()
    model = DeviationDiagnoser().fit(X, labels, names=names)
    path = model.save(tmp_path / "m.json")
    data = json.loads(path.read_text())
    assert data["format_version"] == FORMAT_VERSION
    back = DeviationDiagnoser.load(path)
    assert np.array_equal(back.predict_proba(X), model.predict_proba(X))
    assert back.diagnose_vector(X[0]).to_json() == model.diagnose_vector(X[0]).to_json()
    assert back.signature == model.signature
    data["format_version"] = 99
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(DiagnosisError, match="format_version"):
        DeviationDiagnoser.load(tmp_path / "bad.json")
    data["format_version"] = FORMAT_VERSION
    data["model"]["coef"] = data["model"]["coef"][:2]
    (tmp_path / "bad2.json").write_text(json.dumps(data))
    with pytest.raises(DiagnosisError, match="malformed"):
        DeviationDiagnoser.load(tmp_path / "bad2.json")


def test_same_data_same_model_bytes(tmp_path):
    X, labels, names = _synthetic()
    a = DeviationDiagnoser().fit(X, labels, names=names).save(tmp_path / "a.json")
    b = DeviationDiagnoser().fit(X, labels, names=names).save(tmp_path / "b.json")
    assert a.read_bytes() == b.read_bytes()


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


def test_cli_held_out_test_set_and_plot(shared_data, tmp_path, capsys):
    root = shared_data / "hiro_sim"
    train = [str(root / n) for n in SMALL[:-1]]
    held_out = [str(root / "SIME__XX+x0.0085"), str(root / "SIME__XX-y0.0100")]
    out, png = tmp_path / "d.json", tmp_path / "d.png"
    assert main(["diagnose-train", *train, "--cv", "0", "--test", *held_out, "--out", str(out),
                 "--plot", str(png), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["test"]["n_trials"] == 2 and png.stat().st_size > 10_000
    assert sum(map(sum, summary["test"]["all"]["confusion"])) == 2
    # a training trial again as a test trial, --plot without figures: one-line errors
    assert main(["diagnose-train", *train, "--test", train[0], "--out", str(out)]) == 2
    assert "also a training trial" in capsys.readouterr().err
    assert main(["diagnose-train", *train, "--cv", "0", "--plot", str(png),
                 "--out", str(out)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_diagnose_trial_without_the_taxonomy(shared_data, tmp_path):
    """diagnose_trial reads a folder without running the taxonomy (the default model does not
    need it) and gives what the prepared-input path gives."""
    from rcbht.diagnosis import prepare_input
    from rcbht.trial import read_trial

    root = shared_data / "hiro_sim"
    dirs = [root / n for n in SMALL[:-1]]
    model = DeviationDiagnoser(cv_folds=3)
    X = [model.features(prepare_input(d, taxonomy=False)) for d in dirs]
    model.fit(np.asarray(X), [parse_deviation_name(d.name) for d in dirs])
    item = prepare_input(dirs[0], taxonomy=False)
    assert item.matrices is None and item.approach_start == 0.0
    direct = model.diagnose_trial(dirs[0])
    assert direct.to_json() == model.diagnose(item).to_json()
    # the same log shifted by 20 s, its Approach start given: the same diagnosis
    trial = read_trial(dirs[0])
    from dataclasses import replace

    shifted = replace(trial, time_s=trial.time_s + 20.0,
                      state_times_s=tuple(t + 20.0 for t in trial.state_times_s))
    again = model.diagnose_trial(shifted, approach_start_s=20.0)
    assert again.type == direct.type and math.isclose(again.magnitude, direct.magnitude,
                                                      rel_tol=1e-6, abs_tol=1e-9)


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
    """Nested grouped 5-fold CV on the 89 trustworthy SIME trials (issue 11 targets: type
    >= 0.90, sign >= 0.95). Measured (docs/accuracy.md): type 0.966, sign 0.988; the 37
    single-component trials 1.000 / 1.000; sign per component x 1.00, y 0.94, yaw 0.98;
    median error 0.33 mm, 1.03 mm, 18.9 mrad."""
    root = shared_data / "hiro_sim"
    out = tmp_path / "sime.json"
    assert main(["diagnose-train", str(root), "--labels", str(root / "manifest.csv"),
                 "--exclude-untrusted", "--out", str(out), "--json"]) == 0
    cv = json.loads(capsys.readouterr().out)["cross_validation"]
    every, single = cv["all"], cv["single"]
    assert every["n"] == 89 and single["n"] == 37
    assert every["type_accuracy"] >= 0.90
    assert every["sign_accuracy"] >= 0.95
    assert single["type_accuracy"] >= 0.95 and single["sign_accuracy"] >= 0.95
    assert all(v >= 0.90 for v in every["component_sign_accuracy"].values())
    # magnitudes: median error well inside the generator ranges (20 mm, 10 mm, 0.5 rad)
    mae = every["median_abs_error"]
    assert mae["x"] < 0.001 and mae["y"] < 0.002 and mae["yaw"] < 0.03


def test_bundled_diagnoser_is_current():
    """The bundled model (pivot/models/diagnoser_paper.json) loads with this code, was fitted
    on a single-component sweep of all three types and met the targets in its own grouped CV."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "pivot" / "models" / "diagnoser_paper.json"
    model = DeviationDiagnoser.load(path)
    cv = model.training_["cross_validation"]["all"]
    assert min(model.training_["types"].values()) >= 30
    assert cv["type_accuracy"] >= 0.90 and cv["sign_accuracy"] >= 0.95
