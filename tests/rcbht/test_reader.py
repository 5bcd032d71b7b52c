"""Reader: file names, formats, the state vector, and one clear error per defect class."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from rcbht.profiles import for_strategy, get_profile, profile_names
from rcbht.trial import (
    TrialFormatError,
    find_trials,
    read_trial,
    state_vector,
    trial_state_vector,
)


def _wrench_lines(n: int = 12, dt: float = 0.005) -> list[str]:
    return [
        f"{k * dt:.3f}\t" + "".join(f"{v} \t" for v in (k, -k, 0.5, 0, 1e-3, -2))
        for k in range(n)
    ]


def _write_trial(folder: Path, wrench: list[str] | str, states: str = "0\n0.02\n",
                 wrench_name: str = "R_Torques.dat", state_name: str = "R_State.dat") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    text = wrench if isinstance(wrench, str) else "\n".join(wrench) + "\n"
    (folder / wrench_name).write_text(text)
    (folder / state_name).write_text(states)
    return folder


def test_reads_trailing_tabs_and_period(tmp_path):
    trial = read_trial(_write_trial(tmp_path / "t1", _wrench_lines(20, 0.01)))
    assert trial.wrench.shape == (20, 6)
    assert trial.time_s[3] == 0.03
    assert trial.period_s == pytest.approx(0.01)
    assert trial.state_times_s == (0.0, 0.02)
    assert trial.arm == "R" and trial.name == "t1"
    np.testing.assert_array_equal(trial.wrench[:, 0], np.arange(20))


def test_old_names_left_arm_and_space_separated(tmp_path):
    lines = [" ".join(str(v) for v in (k * 0.005, 1, 2, 3, 4, 5, 6)) for k in range(8)]
    folder = _write_trial(tmp_path / "old", lines, "0\n", "Torques.dat", "State.dat")
    assert read_trial(folder).wrench.shape == (8, 6)
    (folder / "L_Torques.dat").write_text("\n".join(lines))
    (folder / "L_State.dat").write_text("0\n")
    left = read_trial(folder, arm="L")
    assert left.arm == "L" and left.state_times_s == (0.0,)


def test_left_arm_uses_right_state_file_as_original(tmp_path):
    folder = _write_trial(tmp_path / "two", _wrench_lines(), "0\n0.02\n")
    (folder / "L_Torques.dat").write_text("\n".join(_wrench_lines()) + "\n")
    (folder / "L_State.dat").write_text("0\n")
    left = read_trial(folder, arm="L")
    assert left.arm == "L" and left.state_times_s == (0.0, 0.02)  # E-34
    assert read_trial(folder, arm="L", state_arm="L").state_times_s == (0.0,)


def test_state_vector_rules():
    assert list(state_vector([0, 1, 2, 3], 5.0)) == [0, 1, 2, 3, 5.0]
    assert list(state_vector([0, 1, 2, 3, 4], 5.0)) == [0, 1, 2, 3, 5.0]  # 5th replaced
    assert list(state_vector([0, 1, 5.0], 5.0)) == [0, 1, 5.0]  # already ends at t_end
    assert list(state_vector([0, 32.99], 3.415)) == [0, 32.99, 3.415]  # non-monotonic kept
    assert list(state_vector([0], 3.0)) == [0, 3.0]


def test_state_times_beyond_data_kept_as_original(tmp_path):
    folder = _write_trial(tmp_path / "late", _wrench_lines(10), "0.0\n52.61")
    trial = read_trial(folder)
    assert list(trial_state_vector(trial)) == [0.0, 52.61, 0.045]
    with pytest.raises(TrialFormatError, match=r"R_State.dat:2: .*beyond the last sample"):
        read_trial(folder, strict_states=True)


def test_several_numbers_per_state_line_use_first(tmp_path):
    folder = _write_trial(tmp_path / "s54", _wrench_lines(10), "0.01\t0.03\t")
    assert read_trial(folder).state_times_s == (0.01,)


@pytest.mark.parametrize(
    ("wrench", "states", "pattern"),
    [
        ("", "0\n", r"R_Torques.dat: empty file"),
        (None, "", r"R_State.dat: empty file"),
        ("0 1 2 3 4 5\n0.005 1 2 3 4 5\n", "0\n", r"R_Torques.dat:1: 6 columns, expected 7"),
        ("wrong_cols", "0\n", r"R_Torques.dat:4: 8 columns, expected 7 as on line 1"),
        ("text", "0\n", r"R_Torques.dat:3: not a number: '1.0x'"),
        ("nan", "0\n", r"R_Torques.dat:5: non-finite value 'nan'"),
        ("inf", "0\n", r"R_Torques.dat:2: non-finite value '-inf'"),
        ("decreasing", "0\n", r"R_Torques.dat:4: non-monotonic time"),
        ("duplicate", "0\n", r"R_Torques.dat:6: duplicate time"),
        ("short", "0\n", r"R_Torques.dat: 5 samples, at least 6 needed"),
        (None, "0\nabc\n", r"R_State.dat:2: not a number: 'abc'"),
        (None, "0\nnan\n", r"R_State.dat:2: non-finite value"),
        (None, "-1\n0.01\n", r"R_State.dat:1: state time -1.0 before the first sample"),
    ],
)
def test_defect_classes_one_line_error(tmp_path, wrench, states, pattern):
    lines = _wrench_lines(12)
    if wrench is None:
        text = lines
    elif wrench == "wrong_cols":
        lines[3] += "7 \t"
        text = lines
    elif wrench == "text":
        lines[2] = lines[2].replace("2 \t", "1.0x \t", 1)
        text = lines
    elif wrench == "nan":
        lines[4] = lines[4].replace("0.5", "nan")
        text = lines
    elif wrench == "inf":
        lines[1] = lines[1].replace("-2", "-inf")
        text = lines
    elif wrench == "decreasing":
        lines[3] = "0.001" + lines[3][5:]
        text = lines
    elif wrench == "duplicate":
        lines[5] = lines[4][:5] + lines[5][5:]
        text = lines
    elif wrench == "short":
        text = lines[:5]
    else:
        text = wrench
    folder = _write_trial(tmp_path / "bad", text, states)
    with pytest.raises(TrialFormatError, match=pattern) as info:
        read_trial(folder)
    message = str(info.value)
    assert "\n" not in message and str(folder) in message


def test_missing_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_trial(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="R_Torques.dat or Torques.dat"):
        read_trial(tmp_path / "empty")


def test_find_trials(tmp_path):
    a = _write_trial(tmp_path / "root" / "b_trial", _wrench_lines())
    b = _write_trial(tmp_path / "root" / "group" / "a_trial", _wrench_lines(),
                     wrench_name="Torques.dat")
    (tmp_path / "root" / "notes.txt").write_text("x")
    (tmp_path / "root" / "other").mkdir()
    (tmp_path / "root" / "other" / "R_State.dat").write_text("0\n")
    assert find_trials([tmp_path / "root"]) == sorted([a, b])
    assert find_trials([a, tmp_path / "root"]) == sorted([a, b])
    assert find_trials([a]) == [a]
    assert find_trials([tmp_path / "root" / "notes.txt"]) == []
    (tmp_path / "root" / "group" / "loop").symlink_to(tmp_path / "root")  # cycle: no hang
    assert find_trials([tmp_path / "root"]) == sorted([a, b])
    with pytest.raises(FileNotFoundError):
        find_trials([tmp_path / "missing"])


def test_profiles():
    assert profile_names() == ("rcbht-2016", "paper-2012")
    p = get_profile()
    assert p.name == "rcbht-2016" and p.primitives.thresholds.pimp == 70.0
    paper = get_profile("paper-2012")
    assert paper.primitives.thresholds.bpos == pytest.approx(667.3333333)
    assert paper.primitives.thresholds.sneg == pytest.approx(-2.0)
    with pytest.raises(ValueError, match="rcbht-2016, paper-2012"):
        get_profile("nope")


@pytest.mark.shared
def test_shared_state_vectors_match_oracle(shared_data):
    """SD after the end-time rule equals the oracle's ``state.csv`` on every readable trial."""
    checked = 0
    for trial_dir in find_trials([shared_data]):
        ref_path = trial_dir / "rcbht_octave" / "full_precision" / "state.csv"
        if not ref_path.exists():
            continue
        try:
            trial = read_trial(trial_dir)
        except TrialFormatError:
            continue
        with open(ref_path) as fh:
            ref = [float(row[0]) for row in list(csv.reader(fh))[1:]]
        assert list(trial_state_vector(trial)) == ref, trial_dir.name
        checked += 1
    assert checked >= 200


def test_strategy_constants():
    base = get_profile()
    assert for_strategy(base, "SIM_HIRO_ONE_SA_SUCCESS") == base
    pa10 = for_strategy(base, "SIM_PA10_ONE_PA_SUCCESS")
    assert pa10.primitives.fit_threshold == 0.70 and pa10.compositions.sim_time_step == 0.001
    assert pa10.primitives.thresholds.bpos == 100.0
    assert pa10.primitives.moment_scale_below_domain is None
    failure = for_strategy(base, "SIM_HIRO_ONE_SA_FAILURE")
    assert failure.primitives.moment_scale_below_domain == 4.0
    assert for_strategy(base, "SIM_BAXTER_ONE_SA_SUCCESS").primitives.moment_scale_below_domain \
        is None
    paper = get_profile("paper-2012")
    assert for_strategy(paper, "SIM_PA10_ONE_PA_SUCCESS") == paper
