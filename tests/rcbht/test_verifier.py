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
