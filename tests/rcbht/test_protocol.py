"""Verifier protocol: groups (aliases, duplicates, near-duplicate runs) never straddle folds;
metrics; the session breakdown that exposes a session leak."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rcbht.protocol import (
    TrialRecord,
    assign_groups,
    binary_metrics,
    load_split,
    outer_splits,
    session_of,
    summarise,
)


def _rec(tid: str, label: int, **kw) -> TrialRecord:
    return TrialRecord(trial_id=tid, split="t", source=kw.pop("source", "S"), label=label,
                       path=Path(tid), t_last=10.0, n_state_times=4, failed_state=None, **kw)


def test_aliases_duplicates_and_deviations_share_a_group():
    rows = [
        _rec("A", 1, source_path="x/A"),
        _rec("B", 0, aliases=("old/A",)),            # alias naming A's folder
        _rec("C", 0, duplicate_of="D"),
        _rec("D", 0),
        _rec("E", 0, deviation=("+0.0075", "", "")),
        _rec("F", 0, deviation=("+0.0075", "", "")),  # same deviation: near-duplicate run
        _rec("G", 0, deviation=("+0.0075", "", ""), source="other"),
        _rec("H", 1, wrench_sha1="abc"),
        _rec("I", 1, wrench_sha1="abc"),
        _rec("J", 1),
    ]
    assign_groups(rows)
    g = {r.trial_id: r.group for r in rows}
    assert g["A"] == g["B"] and g["C"] == g["D"] and g["E"] == g["F"] and g["H"] == g["I"]
    assert len({g["A"], g["C"], g["E"], g["G"], g["H"], g["J"]}) == 6


def test_outer_folds_never_split_a_group():
    rng = np.random.default_rng(0)
    rows = [_rec(f"T{i}", int(i % 3 == 0), deviation=(str(i // 2), "", "")) for i in range(60)]
    rng.shuffle(rows)
    assign_groups(rows)
    groups = np.array([r.group for r in rows])
    for train, test in outer_splits(rows, 5, seed=1):
        assert not set(groups[train]) & set(groups[test])
        assert {rows[i].label for i in test} == {0, 1}


def test_metrics_and_mixed_session_breakdown():
    m = binary_metrics(np.array([1, 1, 0, 0]), np.array([1, 0, 0, 0]), np.array([.9, .4, .1, .2]))
    assert m["balanced_accuracy"] == pytest.approx(0.75) and m["accuracy"] == 0.75
    assert m["confusion"] == {"tp": 1, "fn": 1, "tn": 2, "fp": 0}
    assert m["brier"] == pytest.approx((0.01 + 0.36 + 0.01 + 0.04) / 4)
    # a verdict that only recognises the session scores well overall, at chance within it
    rows = [_rec("X__20121127-S-1", 1), _rec("X__20121127-S-2", 1),
            _rec("X__20160930-S-3", 1), _rec("X__20160930-E-4", 0)]
    res = summarise(rows, [1, 1, 0, 0])
    assert res["balanced_accuracy"] == pytest.approx(5 / 6)
    assert res["mixed_sessions"]["sessions"] == ["20160930"]
    assert res["mixed_sessions"]["balanced_accuracy"] == pytest.approx(0.5)
    assert session_of("SIME__XX+x0.0075") == "undated"


@pytest.mark.shared
def test_shared_manifests_groups(shared_data):
    sim = load_split(shared_data, "hiro_sim")
    assert len(sim) == 140 and len({r.group for r in sim}) < 140
    by_id = {r.trial_id: r for r in sim}
    # XX+x0.0075__FC002+x0.0075 and FC005b+x0.0075... carry the same deviation
    a = by_id["SIME__XX+x0.0075"]
    b = by_id["SIME__XX+x0.0075__FC002+x0.0075"]
    assert a.group == b.group
    real = load_split(shared_data, "real_hiro")
    assert len(real) == 67


@pytest.mark.parametrize("option, value", [("--folds", "1"), ("--outer-seed", "-1")])
def test_protocol_bad_folds_or_seed_is_one_line_exit_2(tmp_path, capsys, option, value):
    from rcbht.cli import main

    (tmp_path / "split").mkdir()
    (tmp_path / "split" / "manifest.csv").write_text("trial_id,label\n")
    out = tmp_path / "out"
    assert main(["evaluate", "--protocol", "--shared", str(tmp_path), "--splits", "split",
                 option, value, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert option in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_protocol_unknown_exclude_is_one_line_exit_2(tmp_path, capsys):
    from rcbht.cli import main

    (tmp_path / "split").mkdir()
    (tmp_path / "split" / "manifest.csv").write_text("trial_id,label\nT1,success\n")
    out = tmp_path / "out"
    assert main(["evaluate", "--protocol", "--shared", str(tmp_path), "--splits", "split",
                 "--exclude", "T2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--exclude" in err and "'T2'" in err and len(err.splitlines()) == 1
    assert not out.exists()


@pytest.mark.shared
def test_protocol_exclude_leaves_the_trial_out(shared_data):
    from rcbht.protocol import ProtocolConfig, run_protocol

    doubtful = "SIMS__20160911-2136-SideApproach-S"
    cfg = ProtocolConfig(outer_folds=2, variants=("no_state_features",), with_prcbht=False,
                         prcbht_profiles=(), progress=False, exclude=(doubtful,))
    report = run_protocol(shared_data, cfg, ("hiro_sim",))
    assert report["splits"]["hiro_sim"]["n"] == 139
    assert report["config"]["exclude"] == (doubtful,)
    with pytest.raises(ValueError, match="exclude: no trial 'nope'"):
        run_protocol(shared_data, ProtocolConfig(exclude=("nope",), progress=False),
                     ("hiro_sim",))
