"""``rcbht analyze``: outputs, report, JSON, plot, and one clear error per input defect."""

from __future__ import annotations

import gzip
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rcbht.cli import main

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "tests" / "fixtures" / "authors"
SIME = FIXTURES / "SIME__XX+x0.0008-y0.006+r0.1443"
SIMS = FIXTURES / "SIMS__Trial__20120427-1122-SideApproach-S"
AXES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


def copy_inputs(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True)
    for f in src.glob("*.dat"):
        shutil.copy(f, dst / f.name)
    return dst


def test_analyze_folder_of_trials(tmp_path, capsys):
    data = tmp_path / "logs"
    copy_inputs(SIME, data / SIME.name)
    copy_inputs(SIMS, data / "nested" / SIMS.name)
    (data / "notes.txt").write_text("not a trial\n")
    (data / "empty_folder").mkdir()
    out = tmp_path / "out"
    assert main(["analyze", str(data), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted([SIME.name, SIMS.name])
    for trial in (SIME, SIMS):
        res = out / trial.name
        for axis in AXES:
            assert (res / "llBehaviors" / f"llBehaviors_{axis}.txt").read_text() == (
                trial / "rcbht_octave" / "llBehaviors" / f"llBehaviors_{axis}.txt").read_text()
            assert (res / "Composites" / f"Composites_{axis}.txt").read_text() == (
                trial / "rcbht_octave" / "Composites" / f"Composites_{axis}.txt").read_text()
            with gzip.open(trial / "rcbht_octave" / "Segments" / f"Segement_{axis}.txt.gz",
                           "rt") as fh:
                assert (res / "Segments" / f"Segement_{axis}.txt").read_text() == fh.read()
        assert (res / "hlBehaviors" / "hlBehaviors.txt").read_text() == (
            trial / "rcbht_octave" / "hlBehaviors" / "hlBehaviors.txt").read_text()
        doc = json.loads((res / "rcbht.json").read_text())
        assert doc["trial"]["name"] == trial.name
    report = capsys.readouterr().out
    assert "HLB 1 1 1 1  verdict: success" in report
    assert "HLB 1 0  verdict: failure (failed state: Rotation)" in report
    # per axis and per state, the LLB sequence
    assert any(line.strip().startswith("My  Approach:") and "| Mating:" in line
               for line in report.splitlines())


def test_analyze_json_plot_profile_and_rerun(tmp_path, capsys):
    trial = copy_inputs(SIME, tmp_path / SIME.name)
    out = tmp_path / "out"
    args = ["analyze", str(trial), "--out", str(out), "--json", "--plot",
            "--profile", "paper-2012"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["profile"] == "paper-2012" and summary["trial"] == SIME.name
    assert set(summary["llbs"]) == set(AXES)
    png = out / SIME.name / "rcbht.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()
    assert main(["analyze", str(trial), "--out", str(out)]) == 0  # a re-run replaces it whole
    assert not png.exists()
    assert [p.name for p in out.iterdir()] == [SIME.name]


def test_python_dash_m(tmp_path):
    trial = copy_inputs(SIME, tmp_path / SIME.name)
    res = subprocess.run([sys.executable, "-m", "rcbht", "analyze", str(trial), "--out",
                          str(tmp_path / "o")], cwd=REPO, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "Fz  Approach:" in res.stdout


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines(keepends=True)


def _edit_wrench(trial: Path, lineno: int, text: str) -> None:
    lines = _lines(trial / "R_Torques.dat")
    lines[lineno - 1] = text
    (trial / "R_Torques.dat").write_text("".join(lines))


def _defect_empty(t):
    (t / "R_Torques.dat").write_text("")
    return "R_Torques.dat", "empty"


def _defect_columns(t):
    _edit_wrench(t, 10, "0.045\t1.0 \t2.0 \t3.0 \t\n")
    return "R_Torques.dat:10", "columns"


def _defect_text(t):
    _edit_wrench(t, 12, "0.055\t1.0 \tabc \t3.0 \t0 \t0 \t0 \t\n")
    return "R_Torques.dat:12", "not a number"


def _defect_nan(t):
    _edit_wrench(t, 7, "0.03\t1.0 \tnan \t3.0 \t0 \t0 \t0 \t\n")
    return "R_Torques.dat:7", "non-finite"


def _defect_inf(t):
    _edit_wrench(t, 8, "0.035\t1.0 \t2.0 \t-inf \t0 \t0 \t0 \t\n")
    return "R_Torques.dat:8", "non-finite"


def _defect_non_monotonic(t):
    _edit_wrench(t, 20, "0.05\t1.0 \t2.0 \t3.0 \t0 \t0 \t0 \t\n")
    return "R_Torques.dat:20", "non-monotonic"


def _defect_duplicate(t):
    _edit_wrench(t, 20, "0.09\t1.0 \t2.0 \t3.0 \t0 \t0 \t0 \t\n")
    return "R_Torques.dat:20", "duplicate"


def _defect_too_few(t):
    (t / "R_Torques.dat").write_text("".join(_lines(t / "R_Torques.dat")[:5]))
    return "R_Torques.dat", "samples"


def _defect_state_before_data(t):
    (t / "R_State.dat").write_text("0.0\n-1.5\n")
    return "R_State.dat:2", "before the first sample"


def _defect_state_empty(t):
    (t / "R_State.dat").write_text("")
    return "R_State.dat", "empty"


def _defect_state_text(t):
    (t / "R_State.dat").write_text("0.0\nthree\n")
    return "R_State.dat:2", "not a number"


def _defect_missing_state(t):
    (t / "R_State.dat").unlink()
    return "R_State.dat", "no "


DEFECTS = [_defect_empty, _defect_columns, _defect_text, _defect_nan, _defect_inf,
           _defect_non_monotonic, _defect_duplicate, _defect_too_few,
           _defect_state_before_data, _defect_state_empty, _defect_state_text,
           _defect_missing_state]


@pytest.mark.parametrize("defect", DEFECTS, ids=lambda f: f.__name__.removeprefix("_defect_"))
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, defect):
    data = tmp_path / "logs"
    copy_inputs(SIMS, data / "a_good_trial")  # a good trial beside the bad one: still nothing
    bad = copy_inputs(SIME, data / "b_bad_trial")
    where, what = defect(bad)
    out = tmp_path / "out"
    assert main(["analyze", str(data), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith("rcbht analyze: error: ")
    assert where in err and what in err, err
    assert not out.exists()


def test_no_trial_and_unknown_profile(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["analyze", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    assert "no trial folder" in capsys.readouterr().err
    assert main(["analyze", str(tmp_path / "missing")]) == 2
    assert "no such file" in capsys.readouterr().err
    trial = copy_inputs(SIME, tmp_path / "t")
    assert main(["analyze", str(trial), "--profile", "nope", "--out", str(tmp_path / "o")]) == 2
    assert "rcbht-2016" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_left_arm_files_get_the_L_suffix(tmp_path):
    trial = copy_inputs(SIME, tmp_path / SIME.name)
    shutil.copy(trial / "R_Torques.dat", trial / "L_Torques.dat")
    assert main(["analyze", str(trial), "--out", str(tmp_path / "L"), "--arm", "L"]) == 0
    assert main(["analyze", str(trial), "--out", str(tmp_path / "R")]) == 0
    left, right = tmp_path / "L" / SIME.name, tmp_path / "R" / SIME.name
    for axis in AXES:
        assert (left / "llBehaviors" / f"llBehaviors_{axis}_L.txt").read_text() == (
            right / "llBehaviors" / f"llBehaviors_{axis}.txt").read_text()
        assert (left / "Segments" / f"Segement_{axis}_L.txt").is_file()
    # the left arm uses the right arm's state file (E-34), so the HLB is the same
    assert (left / "hlBehaviors" / "hlBehaviors_L.txt").read_text() == (
        right / "hlBehaviors" / "hlBehaviors.txt").read_text()


def test_analysis_hazard_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    import rcbht.taxonomy

    def hazard(trial, profile):
        raise rcbht.taxonomy.AnalysisError(f"{trial.path}: Fx: refinement R1 would hang")

    monkeypatch.setattr(rcbht.taxonomy, "analyze", hazard)
    trial = copy_inputs(SIME, tmp_path / SIME.name)
    assert main(["analyze", str(trial), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and SIME.name in err and "R1" in err
    assert not (tmp_path / "o").exists()
