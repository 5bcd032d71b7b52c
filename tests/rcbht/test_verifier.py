"""SnapVerifier: JSON round trip, synthetic success vs jam, unreached Snap, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rcbht.verifier import FORMAT_VERSION, ModelFormatError, SnapVerifier, trial_matrices

DT = 0.005


def _smooth_step(t: np.ndarray, t0: float, width: float) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh((t - t0) / width))


def _write_trial(folder: Path, kind: str, seed: int) -> Path:
    """A synthetic side-approach log: Approach 0-2 s, Rotation 2-4 s, Snap 4-5 s, Mating.

    success: contact at 2 s, a sharp snap impulse in Fz/My at ~4.5 s, then a steady mating
    force; recording to ~8 s. jam: the same contact, then the force keeps climbing and wobbling
    without a snap; the state machine never leaves Rotation (state file 0; 2) and the
    recording stops at ~5.5 s.
    """
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(-0.05, 0.05)
    t_end = (8.0 if kind == "success" else 5.5) + rng.uniform(0, 0.5)
    t = np.arange(0.0, t_end + 1e-9, DT)
    w = 0.05 * rng.standard_normal((t.size, 6))
    contact = _smooth_step(t, 2.0 + jitter, 0.05)
    w[:, 0] += 2.0 * contact
    w[:, 2] += 8.0 * contact
    if kind == "success":
        snap_t = 4.5 + jitter
        pulse = np.exp(-(((t - snap_t) / 0.03) ** 2))
        w[:, 2] += 25.0 * pulse + 4.0 * _smooth_step(t, snap_t, 0.02)
        w[:, 4] += 3.0 * pulse
        states = [0.0, 2.0 + jitter, 4.0 + jitter, 5.0 + jitter]
    elif kind in ("stall", "wobble"):  # every state entered, no snap: two kinds of failure
        t_end = 8.0 + rng.uniform(0, 0.5)
        t = np.arange(0.0, t_end + 1e-9, DT)
        w = 0.05 * rng.standard_normal((t.size, 6))
        contact = _smooth_step(t, 2.0 + jitter, 0.05)
        w[:, 0] += 2.0 * contact
        w[:, 2] += 8.0 * contact
        if kind == "wobble":  # the snap stage fights back: a strong torque wobble from 4 s
            late = _smooth_step(t, 4.0 + jitter, 0.05)
            w[:, 3] += 4.0 * np.sin(11 * t) * late
            w[:, 4] += 5.0 * np.sin(8 * t) * late
        states = [0.0, 2.0 + jitter, 4.0 + jitter, 5.0 + jitter]
    else:
        w[:, 2] += 6.0 * np.clip(t - 2.0, 0, None) * contact + 2.0 * np.sin(9 * t) * contact
        w[:, 4] += 0.8 * np.sin(7 * t) * contact
        states = [0.0, 2.0 + jitter]
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / "R_Torques.dat").open("w") as fh:
        for k in range(t.size):
            fh.write(f"{t[k]:.3f}\t" + "".join(f"{v:.6g} \t" for v in w[k]) + "\n")
    (folder / "R_State.dat").write_text("".join(f"{v:.3f}\n" for v in states))
    return folder


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthetic")
    train = [_write_trial(root / f"{k}{s}", k, s)
             for k in ("success", "jam") for s in range(4)]
    labels = ["success"] * 4 + ["failure"] * 4
    test_ok = _write_trial(root / "test_success", "success", 101)
    test_jam = _write_trial(root / "test_jam", "jam", 202)
    model = SnapVerifier(model_type="logistic_regression", inner_folds=4).fit(train, labels)
    # the taxonomy of every trial once, for the tests that refit (trial folders -> matrices)
    mats = {p: trial_matrices(p) for p in [*train, test_ok, test_jam]}
    return {"root": root, "train": train, "labels": labels, "ok": test_ok, "jam": test_jam,
            "model": model, "mats": mats}


def test_separates_synthetic_success_from_jam(synthetic):
    model = synthetic["model"]
    p = model.predict_proba([synthetic["ok"], synthetic["jam"]])[:, 1]
    assert p[0] > 0.5 > p[1]
    assert model.predict([synthetic["ok"], synthetic["jam"]]) == ["success", "failure"]


def test_trial_that_never_reaches_snap_fails_in_snap_or_earlier(synthetic):
    res = synthetic["model"].verify([synthetic["jam"]], top_k=5)[0]
    assert res["verdict"] == "failure"
    assert res["failed_state"] in ("Rotation", "Snap")
    assert "Snap" not in res["states_reached"]
    assert res["top_features"] and all("feature" in f for f in res["top_features"])
    ok = synthetic["model"].verify([synthetic["ok"]])[0]
    assert ok["verdict"] == "success" and ok["failed_state"] is None


@pytest.mark.parametrize("model_type", ["logistic_regression", "gradient_boosting", "auto"])
def test_json_round_trip_gives_identical_probabilities(synthetic, tmp_path, model_type):
    mats = synthetic["mats"]
    model = SnapVerifier(model_type=model_type, inner_folds=4, random_state=3)
    model.fit([mats[p] for p in synthetic["train"]], synthetic["labels"])
    trials = [mats[p] for p in (synthetic["ok"], synthetic["jam"], *synthetic["train"][:3])]
    X = model.features(trials)
    path = model.save(tmp_path / f"{model_type}.json")
    loaded = SnapVerifier.load(path)
    np.testing.assert_array_equal(model.predict_proba_features(X),
                                  loaded.predict_proba_features(X))
    assert model.verify(trials, top_k=3) == loaded.verify(trials, top_k=3)
    json.loads(path.read_text())  # plain JSON
    # the serialised trees reproduce scikit-learn's own decision function
    if model.scorer_["kind"] == "gradient_boosting":
        from sklearn.ensemble import GradientBoostingClassifier

        from rcbht.verifier import _gbt_from_sklearn, score_raw

        Xc = X[:, model.columns_]
        y = np.array([1, 0, 1, 1, 1])
        gbt = GradientBoostingClassifier(n_estimators=5, max_depth=2, random_state=0).fit(Xc, y)
        np.testing.assert_allclose(score_raw(_gbt_from_sklearn(gbt, Xc), Xc),
                                   gbt.decision_function(Xc), rtol=0, atol=1e-12)


@pytest.mark.parametrize("calibration", ["isotonic", "auto"])
def test_isotonic_and_auto_calibration_round_trip(synthetic, tmp_path, calibration):
    mats = synthetic["mats"]
    model = SnapVerifier(model_type="logistic_regression", inner_folds=4, random_state=1,
                         calibration=calibration)
    model.fit([mats[p] for p in synthetic["train"]], synthetic["labels"])
    if calibration == "isotonic":
        assert model.calibration_["kind"] == "isotonic"
    else:  # auto records the held-out Brier of both calibrators and keeps the lower one
        briers = model.calibration_selection_
        kind = "isotonic" if briers["isotonic"] < briers["platt"] else "platt"
        assert (isinstance(model.calibration_, dict)) == (kind == "isotonic")
    trials = [mats[p] for p in (synthetic["ok"], synthetic["jam"], *synthetic["train"])]
    X = model.features(trials)
    p = model.predict_proba_features(X)[:, 1]
    assert np.all((p > 0.0) & (p < 1.0))  # shrunk towards the prior: never exactly 0 or 1
    assert p[0] > model.threshold_ > p[1]
    loaded = SnapVerifier.load(model.save(tmp_path / "m.json"))
    np.testing.assert_array_equal(p, loaded.predict_proba_features(X)[:, 1])
    assert model.verify(trials, top_k=3) == loaded.verify(trials, top_k=3)


def test_unknown_calibration_is_a_clear_error(synthetic):
    mats = synthetic["mats"]
    with pytest.raises(ValueError, match="calibration 'sigmoid'"):
        SnapVerifier(calibration="sigmoid").fit([mats[p] for p in synthetic["train"]],
                                               synthetic["labels"])


def test_gbt_contributions_add_up_to_the_score(synthetic):
    mats = synthetic["mats"]
    model = SnapVerifier(model_type="gradient_boosting", inner_folds=4)
    model.fit([mats[p] for p in synthetic["train"]], synthetic["labels"])
    from rcbht.verifier import score_contributions, score_raw

    x = model.features([mats[synthetic["jam"]]])[0, model.columns_]
    total = score_contributions(model.scorer_, x).sum()
    root = model.scorer_["init"] + model.scorer_["learning_rate"] * sum(
        tr["value"][0] for tr in model.scorer_["trees"])
    assert total + root == pytest.approx(score_raw(model.scorer_, x[None, :])[0], abs=1e-9)


@pytest.fixture(scope="module")
def with_failed_states(synthetic):
    """Successes, jams (never reach Snap: "Rotation"), stalls ("Mating") and wobbles ("Snap")
    with their failed states; a verifier with a learned failed-state head fitted on them."""
    root, mats = synthetic["root"], synthetic["mats"]
    kinds = {"stall": "Mating", "wobble": "Snap"}
    train = {k: [trial_matrices(_write_trial(root / f"{k}{s}", k, s)) for s in range(5)]
             for k in kinds}
    test = {k: [trial_matrices(_write_trial(root / f"test_{k}{s}", k, 300 + s))
                for s in range(3)] for k in kinds}
    trials = [mats[p] for p in synthetic["train"]] + train["stall"] + train["wobble"]
    labels = synthetic["labels"] + ["failure"] * 10
    failed = [None] * 4 + ["2 Rotation"] * 4 + ["Mating"] * 5 + ["3 Snap"] * 5
    model = SnapVerifier(model_type="logistic_regression", inner_folds=4).fit(
        trials, labels, failed_states=failed)
    return {"model": model, "test": test, "kinds": kinds, "trials": trials}


def test_learned_head_names_the_failed_state_of_held_out_failures(synthetic, with_failed_states):
    model, test = with_failed_states["model"], with_failed_states["test"]
    head = model.failed_state_head_
    assert head is not None and sorted(head["classes"]) == ["Mating", "Rotation", "Snap"]
    for kind, state in with_failed_states["kinds"].items():
        results = model.verify(test[kind])
        assert [r["verdict"] for r in results] == ["failure"] * 3
        assert [r["failed_state"] for r in results] == [state] * 3, kind
    # the rule alone (no labels) cannot tell the two kinds apart
    rule = SnapVerifier(model_type="logistic_regression", inner_folds=4).fit(
        with_failed_states["trials"], ["success"] * 4 + ["failure"] * 14)
    named = {r["failed_state"] for k in test for r in rule.verify(test[k])}
    assert len(named) == 1
    # a jam never reaches Snap: only Rotation (the one state it completed) may be named
    jam = model.verify([synthetic["mats"][synthetic["jam"]]])[0]
    assert jam["verdict"] == "failure" and jam["failed_state"] == "Rotation"


def test_failed_state_head_masks_unreached_states():
    from rcbht.verifier import failed_state_proba

    head = {"classes": ["Snap", "Mating"], "mean": [0.0], "scale": [1.0],
            "coef": [[0.0], [5.0]], "intercept": [0.0, 0.0], "temperature": 1.0}
    p = failed_state_proba(head, np.array([[1.0], [1.0]]),
                           np.array([[1, 1, 1, 1], [1, 1, 1, 0]], bool))
    assert p[0, 1] > 0.9 and p[1].tolist() == [1.0, 0.0]


def test_failed_state_head_json_round_trip_and_version_1(with_failed_states, tmp_path):
    model, test = with_failed_states["model"], with_failed_states["test"]
    trials = test["stall"] + test["wobble"]
    loaded = SnapVerifier.load(model.save(tmp_path / "head.json"))
    assert loaded.to_dict() == json.loads(json.dumps(model.to_dict()))
    assert model.verify(trials, top_k=3) == loaded.verify(trials, top_k=3)
    # a version-1 file (before the learned head) loads and names states by the rule
    old = model.to_dict()
    old["format_version"] = 1
    del old["failed_state_head"]
    v1 = SnapVerifier.from_dict(old)
    assert v1.failed_state_head_ is None
    assert [r["p_success"] for r in v1.verify(trials)] == [
        r["p_success"] for r in model.verify(trials)]


def test_trial_folder_without_state_file_is_a_clear_error(synthetic, tmp_path):
    folder = _write_trial(tmp_path / "nostate", "success", 5)
    (folder / "R_State.dat").unlink()
    with pytest.raises(FileNotFoundError, match="R_State.dat"):
        synthetic["model"].predict([folder])


def test_model_file_of_another_version_is_a_clear_error(synthetic, tmp_path):
    data = synthetic["model"].to_dict()
    data["format_version"] = FORMAT_VERSION + 1
    path = tmp_path / "future.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ModelFormatError, match=r"future\.json.*version"):
        SnapVerifier.load(path)
    path.write_text(json.dumps({"format": "snapsense-prcbht", "format_version": 1}))
    with pytest.raises(ModelFormatError, match="not a SnapVerifier model file"):
        SnapVerifier.load(path)


def test_fit_needs_both_classes(synthetic):
    with pytest.raises(ValueError, match="both successes and failures"):
        SnapVerifier().fit([synthetic["mats"][p] for p in synthetic["train"][:4]],
                           synthetic["labels"][:4])


FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "authors"


def test_cli_verify_defaults_to_the_bundled_verifier(capsys):
    from rcbht.cli import main
    from rcbht.verifier_cli import bundled_verifier_path

    assert bundled_verifier_path().is_file()
    assert main(["verify", str(FIXTURES), "--json", "--explain", "--top", "3"]) == 0
    out = {v["trial"]: v for v in json.loads(capsys.readouterr().out)}
    assert out["SIME__XX+x0.0008-y0.006+r0.1443"]["verdict"] == "failure"
    assert out["SIME__XX+x0.0008-y0.006+r0.1443"]["failed_state"] in ("Rotation", "Snap")
    assert out["SIMS__Trial__20120427-1122-SideApproach-S"]["verdict"] == "success"
    for v in out.values():
        assert set(v["beliefs"]) == {"Rotation", "Snap", "Mating"}
        assert len(v["top_features"]) == 3
        assert (v["verdict"] == "success") == (v["failed_state"] is None)


def test_cli_train_verify_round_trip_and_bad_input(synthetic, tmp_path, capsys):
    from rcbht.cli import main

    labels = tmp_path / "labels.csv"
    labels.write_text("trial_id,label\n" + "".join(
        f"{p.name},{lab}\n" for p, lab in zip(synthetic["train"], synthetic["labels"],
                                               strict=True)))
    model = tmp_path / "m.json"
    args = ["train", "--model-type", "verifier", *map(str, synthetic["train"]),
            "--labels", str(labels), "--out", str(model), "--verifier-model",
            "logistic_regression"]
    assert main(args) == 0 and model.is_file()
    capsys.readouterr()
    assert main(["verify", str(synthetic["jam"]), "--model", str(model), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verdict"] == "failure"
    # no labels -> exit 2, nothing written
    assert main(["train", "--model-type", "verifier", str(synthetic["ok"]),
                 "--out", str(tmp_path / "x.json")]) == 2
    assert not (tmp_path / "x.json").exists()
    assert "labels" in capsys.readouterr().err
    # a trial without a state file -> exit 2, one line naming the file
    folder = _write_trial(tmp_path / "nostate", "success", 9)
    (folder / "R_State.dat").unlink()
    assert main(["verify", str(folder), "--model", str(model)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "R_State.dat" in err


@pytest.mark.parametrize("layout", ["labels", "sweep_manifest"])
def test_cli_train_reads_the_failed_state_column(synthetic, tmp_path, capsys, layout):
    from rcbht.cli import main

    if layout == "labels":  # the shared manifests' form: label, failed_state "2 Rotation"
        text = "trial_id,label,failed_state\n" + "".join(
            f"{p.name},{lab},{'' if lab == 'success' else '2 Rotation'}\n"
            for p, lab in zip(synthetic["train"], synthetic["labels"], strict=True))
    else:  # `snapsense sweep`'s manifest: outcome, failed_state "Rotation"; a crashed row
        text = "trial_id,status,outcome,failed_state\n" + "".join(
            f"{p.name},ok,{lab},{'' if lab == 'success' else 'Rotation'}\n"
            for p, lab in zip(synthetic["train"], synthetic["labels"], strict=True)
        ) + "trial_crashed,crashed,,\n"
    labels = tmp_path / "labels.csv"
    labels.write_text(text)
    out = tmp_path / "m.json"
    assert main(["train", "--model-type", "verifier", *map(str, synthetic["train"]),
                 "--labels", str(labels), "--out", str(out), "--verifier-model",
                 "logistic_regression"]) == 0
    capsys.readouterr()
    head = json.loads(out.read_text())["failed_state_head"]
    assert head["classes"] == ["Rotation"] and head["counts"]["Rotation"] == 4


def test_cli_train_on_a_sweep_folder_reads_its_manifest(synthetic, tmp_path, capsys):
    import shutil

    from rcbht.cli import main

    sweep = tmp_path / "sweep"
    dirs = [Path(shutil.copytree(p, sweep / p.name)) for p in synthetic["train"]]
    (sweep / "manifest.csv").write_text("trial_id,status,outcome,failed_state\n" + "".join(
        f"{d.name},ok,{lab},{'' if lab == 'success' else 'Rotation'}\n"
        for d, lab in zip(dirs, synthetic["labels"], strict=True)))
    out = tmp_path / "m.json"
    assert main(["train", "--model-type", "verifier", *map(str, dirs), "--out", str(out),
                 "--verifier-model", "logistic_regression"]) == 0  # no --labels: the manifest
    capsys.readouterr()
    assert json.loads(out.read_text())["failed_state_head"]["classes"] == ["Rotation"]


def test_optional_prcbht_feature_group_round_trip(synthetic, tmp_path):
    mats = synthetic["mats"]
    model = SnapVerifier(model_type="logistic_regression", inner_folds=4,
                         prcbht_profile="rcbht-2016")
    model.fit([mats[p] for p in synthetic["train"]], synthetic["labels"])
    assert [n for n in model.feature_names_ if "prcbht" in n] == [
        f"{s}.prcbht_{k}" for s in ("Rotation", "Snap", "Mating") for k in ("belief", "svl_pass")]
    trials = [mats[synthetic["ok"]], mats[synthetic["jam"]]]
    loaded = SnapVerifier.load(model.save(tmp_path / "with_prcbht.json"))
    np.testing.assert_array_equal(model.predict_proba(trials), loaded.predict_proba(trials))
    assert loaded.predict(trials) == ["success", "failure"]


def test_feature_states_keep_only_those_states_windows_and_round_trip(synthetic, tmp_path):
    from rcbht.features import feature_state

    mats = synthetic["mats"]
    model = SnapVerifier(model_type="logistic_regression", inner_folds=4, random_state=1,
                         feature_states=("Snap", "Mating"))
    model.fit([mats[p] for p in synthetic["train"]], synthetic["labels"])
    states = {feature_state(n) for n in model.feature_names_}
    assert states == {"Snap", "Mating", None}  # None: trial-level features
    trials = [mats[p] for p in (synthetic["ok"], synthetic["jam"])]
    p = model.predict_proba_features(model.features(trials))[:, 1]
    assert p[0] > model.threshold_ > p[1]  # the jam shows in Snap and Mating
    loaded = SnapVerifier.load(model.save(tmp_path / "m.json"))
    assert loaded.feature_states == ["Snap", "Mating"]
    np.testing.assert_array_equal(p, loaded.predict_proba_features(loaded.features(trials))[:, 1])
    for bad in ((), ("Seated",)):
        with pytest.raises(ValueError, match="feature_states"):
            SnapVerifier(feature_states=bad).fit([mats[p] for p in synthetic["train"]],
                                                 synthetic["labels"])


def test_cli_unknown_feature_state_is_one_line_exit_2(tmp_path, capsys):
    from rcbht.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["train", "--model-type", "verifier", str(tmp_path), "--feature-states", "Seated",
              "--out", str(tmp_path / "m.json")])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and "--feature-states" in err and "'Seated'" in err
    assert len(err.splitlines()) == 1 and not (tmp_path / "m.json").exists()
