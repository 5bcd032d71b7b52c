"""Whole taxonomy: fidelity on the shipped fixtures (no ../shared needed) and on shared trials,
robustness over random signals, the JSON of all layers, and package layering."""

from __future__ import annotations

import ast
import csv
import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rcbht.profiles import get_profile
from rcbht.taxonomy import AnalysisError, Taxonomy, analyze
from rcbht.trial import Trial, find_trials, read_trial
from rcbht.writers import format_hlbehaviors, format_llbehaviors

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "tests" / "fixtures" / "authors"
AXES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


def oracle_stages(trial_dir: Path) -> dict[tuple[str, str, str], np.ndarray]:
    """(layer, axis, stage) -> matrix from the oracle's full-precision dumps."""
    fp = trial_dir / "rcbht_octave" / "full_precision"
    out: dict[tuple[str, str, str], list] = {}
    for layer in ("segments", "composites", "llbs"):
        with gzip.open(fp / f"{layer}.csv.gz", "rt") as fh:
            rows = csv.reader(fh)
            next(rows)
            for rec in rows:
                out.setdefault((layer, rec[0], rec[1]), []).append([float(v) for v in rec[3:]])
    return {k: np.array(v) for k, v in out.items()}


def oracle_hlb(trial_dir: Path) -> tuple[int, ...] | None:
    path = trial_dir / "rcbht_octave" / "full_precision" / "hlb.csv"
    if not path.is_file():
        return None
    return tuple(int(v) for v in path.read_text().splitlines()[1].split(","))


def assert_matches_oracle(trial_dir: Path) -> Taxonomy:
    """Every stage of every layer within 1e-9 (the dumps carry 12 digits), the final LLB and
    HLB files byte for byte, and the HLB vector."""
    tax = analyze(read_trial(trial_dir))
    ref = oracle_stages(trial_dir)
    for axis, ax in tax.axes.items():
        for layer, stages in ax.stages.items():
            for stage, ours in stages.items():
                theirs = ref.get((layer, axis, stage), np.zeros((0, ours.shape[1])))
                assert ours.shape == theirs.shape, (trial_dir.name, axis, layer, stage)
                np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9,
                                           err_msg=f"{trial_dir.name} {axis} {layer} {stage}")
        text = (trial_dir / "rcbht_octave" / "llBehaviors" / f"llBehaviors_{axis}.txt").read_text()
        assert format_llbehaviors(ax.llbs) == text, (trial_dir.name, axis)
    assert tax.hlb == oracle_hlb(trial_dir)
    hl = trial_dir / "rcbht_octave" / "hlBehaviors" / "hlBehaviors.txt"
    assert format_hlbehaviors(tax.hlb) == hl.read_text()
    return tax


FIXTURE_TRIALS = sorted(p for p in FIXTURES.iterdir() if p.is_dir())


def test_fixtures_are_present():
    assert len(FIXTURE_TRIALS) == 4
    assert (FIXTURES / "LICENSE-NOTICE.md").is_file()


@pytest.mark.parametrize("trial_dir", FIXTURE_TRIALS, ids=lambda p: p.name)
def test_fixture_trial_matches_the_octave_oracle(trial_dir):
    tax = assert_matches_oracle(trial_dir)
    assert tax.verdict in ("success", "failure")


def test_fixture_verdicts():
    verdicts = {p.name: analyze(read_trial(p)) for p in FIXTURE_TRIALS}
    sims = verdicts["SIMS__Trial__20120427-1122-SideApproach-S"]
    assert sims.hlb == (1, 1, 1, 1) and sims.verdict == "success" and sims.failed_state is None
    sime = verdicts["SIME__XX+x0.0008-y0.006+r0.1443"]  # state time beyond the data end
    assert sime.hlb == (1, 0) and sime.failed_state == "Rotation"
    reals = verdicts["REALS__20121127-HIROSA-S-18"]
    assert reals.hlb == (1, 1, 0, 1) and reals.failed_state == "Snap"


SHARED_SAMPLE = [
    "hiro_sim/SIMS__20160911-2230-SideApproach-S",
    "hiro_sim/SIME__XX",
    "real_hiro/REALE__20160930-HIRO_ERROR-03",  # the last-bit LLB tie of spec §1.5
    "real_hiro/REALS__20160930-HIRO_SA-S-49",  # five state times
]


@pytest.mark.parametrize("rel", SHARED_SAMPLE)
def test_shared_trials_match_the_octave_oracle(shared_data, rel):
    assert_matches_oracle(shared_data / rel)


def test_trial_without_hlb_reports_why(shared_data):
    # REALS S-54: a 1x2 state file; the original stops in the HLB layer (E-33)
    tax = analyze(read_trial(shared_data / "real_hiro" / "REALS__20160930-HIRO_SA-S-54"))
    assert tax.hlb is None and tax.verdict is None and "no state interval" in tax.hlb_error
    ref = oracle_stages(shared_data / "real_hiro" / "REALS__20160930-HIRO_SA-S-54")
    for axis, ax in tax.axes.items():
        np.testing.assert_allclose(ax.llbs, ref[("llbs", axis, "pass5")], rtol=1e-9, atol=1e-9)


@pytest.mark.slow
def test_all_shared_trials_match_the_octave_oracle(shared_data):
    ok = 0
    for d in find_trials([shared_data / "hiro_sim", shared_data / "real_hiro"]):
        if oracle_hlb(d) is None:
            continue  # the 3 trials where the original errors (rcbht_octave.md, Errors)
        assert_matches_oracle(d)
        ok += 1
    assert ok == 204


# ------------------------------------------------------------------------------ contract


def test_contract_and_label_helpers():
    tax = analyze(read_trial(FIXTURE_TRIALS[0]))
    assert list(tax.axes) == list(AXES)
    for ax in tax.axes.values():
        assert ax.primitives.shape[1] == 7 and ax.compositions.shape[1] == 11
        assert ax.llbs.shape[1] == 17
        assert len(ax.llb_labels()) == len(ax.llb_intervals()) == ax.llbs.shape[0]
        assert ax.llb_intervals()[0][0] == ax.llbs[0, 12]
        assert ax.llb_intervals()[-1][1] == ax.llbs[-1, 15]
        assert len(ax.composition_labels()) == ax.compositions.shape[0]
        assert len(ax.primitive_labels()) == ax.primitives.shape[0]
    assert tax.profile.name == "rcbht-2016"
    assert set(tax.state_llbs) == {n for n, _a, _b in tax.state_intervals()}


def test_to_json_round_trips_every_stage():
    tax = analyze(read_trial(FIXTURE_TRIALS[1]))
    doc = json.loads(json.dumps(tax.to_json()))
    assert doc["profile"] == "rcbht-2016"
    assert doc["hlb"]["vector"] == list(tax.hlb)
    assert list(doc["axes"]) == list(AXES)
    llbs = doc["axes"]["Fz"]["stages"]["llbs"]
    assert set(llbs) == {f"pass{k}" for k in range(6)}
    np.testing.assert_array_equal(np.array(llbs["pass5"]).reshape(-1, 17), tax.axes["Fz"].llbs)
    assert doc["axes"]["Fz"]["labels"]["llbs"] == tax.axes["Fz"].llb_labels()
    assert len(doc["columns"]["llbs"]) == 17


def test_paper_profile_runs_and_differs():
    trial = read_trial(FIXTURE_TRIALS[0])
    paper = analyze(trial, "paper-2012")
    assert paper.profile.name == "paper-2012"
    assert len(paper.axes["Fx"].stages["llbs"]) == 4  # pass0 + 3 refinement cycles
    assert len(paper.axes["Fx"].stages["composites"]) == 4  # pass0 + 3 clean-up cycles
    code = analyze(trial, get_profile("rcbht-2016"))
    assert any(paper.axes[a].primitives.shape != code.axes[a].primitives.shape
               or not np.array_equal(paper.axes[a].primitives, code.axes[a].primitives)
               for a in AXES)


# ------------------------------------------------------------------- robustness (property)

PRIM_LABELS = set(range(1, 10))
MC_CLASSES = set(range(1, 9))  # 8 = u: only the paper's Table I produces it
LLB_CODES = set(range(1, 9))


@st.composite
def random_trials(draw):
    n = draw(st.integers(min_value=6, max_value=260))  # 6 = one regression window
    period = draw(st.sampled_from([0.005, 0.001, 0.01, 0.0137]))
    time_s = np.round(np.arange(n) * period, 6)
    kind = draw(st.sampled_from(["noise", "walk", "steps", "constant"]))
    seed = draw(st.integers(min_value=0, max_value=2**31 - 1))
    rng = np.random.default_rng(seed)
    scale = draw(st.sampled_from([0.001, 0.1, 5.0, 80.0]))
    if kind == "noise":
        wrench = rng.normal(0.0, scale, (n, 6))
    elif kind == "walk":
        wrench = np.cumsum(rng.normal(0.0, scale, (n, 6)), axis=0)
    elif kind == "steps":
        wrench = np.repeat(rng.normal(0.0, scale, (n // 7 + 1, 6)), 7, axis=0)[:n]
    else:
        wrench = np.full((n, 6), scale)
    wrench = np.round(wrench, 6)
    t_end = float(time_s[-1])
    k = draw(st.integers(min_value=1, max_value=4))
    states = tuple([0.0] + sorted(round(float(v), 3) for v in rng.uniform(0, t_end, k - 1)))
    return Trial(name="random", path=Path("random"), time_s=time_s, wrench=wrench,
                 state_times_s=states, period_s=period, arm="R")


def check_invariants(tax: Taxonomy) -> None:
    t0, t_end = float(tax.trial.time_s[0]), float(tax.trial.time_s[-1])
    for ax in tax.axes.values():
        for prims in (ax.raw_primitives, ax.primitives):
            assert prims[0, 3] == t0
            for a, b in zip(prims[:-1], prims[1:], strict=True):
                # consecutive segments share their boundary sample; the only exception is the
                # original's single-sample segment (Finish = Start + Start/20, spec §3.2 n. 4),
                # which overlaps the next one by that amount (also after clean-up merges)
                assert b[3] == a[4] or a[4] == b[3] + b[3] / 20
            assert prims[-1, 4] in (t_end, t_end + t_end / 20)
            assert set(prims[:, 6].astype(int)) <= PRIM_LABELS
        assert set(ax.compositions[:, 0].astype(int)) <= MC_CLASSES
        assert set(ax.llbs[:, 0].astype(int)) <= LLB_CODES
        assert np.all(ax.llbs[:, 12] <= ax.llbs[:, 15])
        assert ax.llbs[0, 12] == t0
        assert all(lbl in {"FX", "CT", "PS", "PL", "AL", "SH", "N"} for lbl in ax.llb_labels())
    if tax.hlb is not None:
        assert set(tax.hlb) <= {0, 1} and len(tax.hlb) == len(tax.state_times_s) - 1
        assert tax.verdict in ("success", "failure")
        assert tax.failed_state in (None, "Rotation", "Snap", "Mating")


@settings(max_examples=int(os.environ.get("RCBHT_HYPOTHESIS_EXAMPLES", "80")), deadline=None,
          derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(random_trials())
def test_random_signals_never_crash_and_segments_tile_time(trial):
    for profile in ("rcbht-2016", "paper-2012"):
        try:
            tax = analyze(trial, profile)
        except AnalysisError as exc:
            # rcbht-2016 reproduces the original's hazards as explicit one-line errors (E-9,
            # E-26); the paper profile fixes them and must never fail
            assert profile == "rcbht-2016" and "\n" not in str(exc)
            continue
        check_invariants(tax)
        json.dumps(tax.to_json())


# ------------------------------------------------------------------------------- layering

FORBIDDEN = ("controlbasis", "robots", "pivot")


def test_rcbht_source_imports_none_of_the_other_packages():
    offenders = []
    for path in sorted((REPO / "rcbht").rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    assert offenders == []


def test_importing_rcbht_loads_none_of_the_other_packages():
    modules = sorted(p.stem for p in (REPO / "rcbht").glob("*.py") if p.stem != "__main__")
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module('rcbht.' + m if m != '__init__' else 'rcbht')\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r}]\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == "[]", out.stderr


def test_write_taxonomy_is_atomic(tmp_path, monkeypatch):
    import rcbht.plot
    from rcbht.writers import write_taxonomy

    tax = analyze(read_trial(FIXTURE_TRIALS[1]))
    out = tmp_path / "res" / "trial"
    write_taxonomy(tax, out)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert len(before) == 3 * 6 + 2  # Segments, Composites, llBehaviors; hlBehaviors, json

    def broken(*_args, **_kw):
        raise RuntimeError("disk full")

    monkeypatch.setattr(rcbht.plot, "plot_taxonomy", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        write_taxonomy(tax, out, plot=True)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before  # the old folder is untouched
    assert sorted(p.name for p in out.parent.iterdir()) == ["trial"]  # no temporary left
