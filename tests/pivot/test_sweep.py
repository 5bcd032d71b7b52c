"""Sweeps: planning, determinism across worker counts, resume, crashes, killed workers, Ctrl-C.

Most tests use :class:`FakeTrial`, a small real trial function that writes a lab-like trial
folder from its seed (so determinism and loss are checked on real bytes in milliseconds); one
runs the real pivot trial, and one runs the Ray backend when ray is installed.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from pivot.sweep import (
    LABELS_NAME,
    MANIFEST_NAME,
    TRIAL_RECORD_NAME,
    SweepError,
    SweepPlan,
    TrialSpec,
    run_sweep,
)

REPO_ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class FakeTrial:
    """Writes R_Torques.dat / R_State.dat / trial.json from the spec; fails past |dx| > 5 mm.

    ``crash_ids`` raise an exception, ``kill_ids`` SIGKILL their own worker process.
    """

    delay_s: float = 0.0
    crash_ids: tuple[int, ...] = ()
    kill_ids: tuple[int, ...] = ()
    banner: bool = False

    def __call__(self, spec: TrialSpec, trial_dir: Path) -> None:
        if self.banner:  # like pybullet's C-level "build time" banner
            os.write(1, b"banner on stdout\n")
        if spec.index in self.kill_ids:
            os.kill(os.getpid(), signal.SIGKILL)
        if spec.index in self.crash_ids:
            raise ValueError(f"simulated crash in trial {spec.index}")
        rng = np.random.default_rng(spec.seed)
        trial_dir.mkdir(parents=True)
        t = np.arange(200) * 0.005
        offset = np.array([spec.dx_m, spec.dy_m, 0, 0, spec.dyaw_rad, 0])
        wrench = rng.normal(size=(200, 6)) + offset
        np.savetxt(trial_dir / "R_Torques.dat", np.column_stack([t, wrench]), delimiter="\t",
                   fmt="%.6f")
        success = abs(spec.dx_m) <= 0.005
        (trial_dir / "R_State.dat").write_text("0.0\n0.2\n0.5\n" + ("0.8\n" if success else ""))
        time.sleep(self.delay_s)
        trial = {"seed": spec.seed, "outcome": "success" if success else "failure",
                 "failed_state": None if success else "Snap",
                 "ground_truth": {"hooks": [
                     {"name": "left", "engaged": success},
                     {"name": "right", "engaged": success or spec.dy_m > 0}]},
                 "abort_reason": None}
        (trial_dir / "trial.json").write_text(json.dumps(trial, indent=1))


PLAN = SweepPlan(n=8, mode="random", dx_range_m=(-0.01, 0.01), dy_range_m=(-0.005, 0.005),
                 dyaw_range_rad=(-0.3, 0.3), seed=7)


def manifest_rows(out: Path, drop=("wall_s",)) -> list[dict[str, str]]:
    with open(out / MANIFEST_NAME, newline="") as fh:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(fh)]


def trial_bytes(out: Path) -> dict[str, bytes]:
    """Every file of every trial folder, except the per-run wall time record."""
    files = {}
    for path in sorted(out.glob("trial_*/**/*")):
        if path.is_file() and path.name != TRIAL_RECORD_NAME:
            files[path.relative_to(out).as_posix()] = path.read_bytes()
    return files


def test_plan_is_deterministic_seeded_and_within_ranges():
    a, b = PLAN.trials(), PLAN.trials()
    assert a == b
    assert len({s.seed for s in a}) == len(a)
    for s in a:
        assert -0.01 <= s.dx_m <= 0.01 and -0.005 <= s.dy_m <= 0.005 and -0.3 <= s.dyaw_rad <= 0.3
    other = SweepPlan(**{**PLAN.__dict__, "seed": 8}).trials()
    assert [s.seed for s in other] != [s.seed for s in a]
    # a random sweep can grow: the first trials of a longer plan are the same
    longer = SweepPlan(**{**PLAN.__dict__, "n": 20}).trials()
    assert longer[:8] == a


def test_grid_plan_covers_the_box_with_its_corners():
    plan = SweepPlan(n=27, mode="grid", dx_range_m=(0.0, 0.01), dy_range_m=(-0.01, 0.01),
                     dyaw_range_rad=(-0.2, 0.2), seed=1)
    specs = plan.trials()
    points = {(s.dx_m, s.dy_m, s.dyaw_rad) for s in specs}
    assert len(points) == 27
    assert {p[0] for p in points} == {0.0, 0.005, 0.01}
    assert (0.0, -0.01, -0.2) in points and (0.01, 0.01, 0.2) in points
    fixed = SweepPlan(n=5, mode="grid", dx_range_m=(0.0, 0.02), seed=1).trials()
    assert [s.dx_m for s in fixed] == pytest.approx([0, 0.005, 0.01, 0.015, 0.02])
    assert all(s.dy_m == 0 and s.dyaw_rad == 0 for s in fixed)


@pytest.mark.parametrize("bad, message", [
    ({"n": 0}, "--n"),
    ({"dx_range_m": (0.01, 0.0)}, "--dx-range"),
    ({"dyaw_range_rad": (0.0, float("nan"))}, "--dyaw-range"),
    ({"mode": "spiral"}, "mode"),
])
def test_bad_plan_is_a_one_line_error(bad, message):
    with pytest.raises(SweepError, match=message):
        SweepPlan(**{**PLAN.__dict__, **bad})


def test_manifest_and_logs_identical_whatever_the_workers(tmp_path):
    one = run_sweep(PLAN, tmp_path / "w1", runner=FakeTrial(), workers=1, progress=False)
    two = run_sweep(PLAN, tmp_path / "w2", runner=FakeTrial(), workers=2, progress=False)
    assert one.n_finished == two.n_finished == 8 and one.n_crashed == 0
    rows = manifest_rows(tmp_path / "w1")
    assert rows == manifest_rows(tmp_path / "w2")
    assert trial_bytes(tmp_path / "w1") == trial_bytes(tmp_path / "w2")
    assert len(trial_bytes(tmp_path / "w1")) == 8 * 3
    # the manifest carries the spec, the ground truth and the per-hook engagement
    specs = PLAN.trials()
    for row, spec in zip(rows, specs, strict=True):
        trial = json.loads((tmp_path / "w1" / spec.trial_id / "trial.json").read_text())
        assert row["trial_id"] == spec.trial_id and int(row["seed"]) == spec.seed
        assert float(row["dx_m"]) == spec.dx_m and float(row["dyaw_rad"]) == spec.dyaw_rad
        assert row["outcome"] == trial["outcome"] and row["status"] == "ok"
        assert row["failed_state"] == (trial["failed_state"] or "")
        assert row["engaged_left"] == str(int(trial["ground_truth"]["hooks"][0]["engaged"]))
    assert {r["outcome"] for r in rows} == {"success", "failure"}
    wall = manifest_rows(tmp_path / "w1", drop=())
    assert all(float(r["wall_s"]) >= 0 for r in wall)
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "w1" / MANIFEST_NAME).stat().st_mode & 0o777 == 0o666 & ~umask
    labels = (tmp_path / "w1" / LABELS_NAME).read_text().splitlines()
    assert labels[0] == "trial_id,label" and len(labels) == 9


def test_rerun_skips_finished_trials_and_redoes_missing_ones(tmp_path):
    out = tmp_path / "s"
    run_sweep(PLAN, out, runner=FakeTrial(), progress=False)
    reference = manifest_rows(out), trial_bytes(out)
    again = run_sweep(PLAN, out, runner=FakeTrial(), progress=False)
    assert again.n_ran == 0 and again.n_skipped == 8
    import shutil

    shutil.rmtree(out / "trial_00003")
    (out / MANIFEST_NAME).unlink()
    third = run_sweep(PLAN, out, runner=FakeTrial(), progress=False)
    assert third.n_ran == 1
    assert (manifest_rows(out), trial_bytes(out)) == reference


def test_crashed_trial_is_recorded_the_sweep_goes_on_and_a_rerun_retries_it(tmp_path):
    out = tmp_path / "s"
    summary = run_sweep(PLAN, out, runner=FakeTrial(crash_ids=(2, 5)), workers=2, progress=False)
    assert summary.n_crashed == 2 and summary.n_finished == 6
    rows = {r["trial_id"]: r for r in manifest_rows(out)}
    assert rows["trial_00002"]["status"] == "crashed"
    assert "simulated crash in trial 2" in rows["trial_00002"]["error"]
    assert rows["trial_00002"]["outcome"] == ""
    assert not (out / "trial_00002").exists()
    record = json.loads((out / "crashed" / "trial_00002.json").read_text())
    assert "ValueError" in record["traceback"]
    fixed = run_sweep(PLAN, out, runner=FakeTrial(), progress=False)
    assert fixed.n_ran == 2 and fixed.n_crashed == 0
    assert not (out / "crashed" / "trial_00002.json").exists()
    clean = tmp_path / "clean"
    run_sweep(PLAN, clean, runner=FakeTrial(), progress=False)
    assert manifest_rows(out) == manifest_rows(clean)
    assert trial_bytes(out) == trial_bytes(clean)


def test_a_killed_worker_loses_only_its_own_trial(tmp_path):
    out = tmp_path / "s"
    summary = run_sweep(PLAN, out, runner=FakeTrial(kill_ids=(3,), delay_s=0.05), workers=2,
                        progress=False)
    rows = {r["trial_id"]: r for r in manifest_rows(out)}
    assert summary.n_finished == 7 and summary.n_crashed == 1
    assert rows["trial_00003"]["status"] == "crashed"
    assert rows["trial_00003"]["error"].startswith("WorkerDied")
    assert all(r["status"] == "ok" for k, r in rows.items() if k != "trial_00003")


def test_another_sweep_in_the_folder_is_refused(tmp_path):
    out = tmp_path / "s"
    run_sweep(SweepPlan(**{**PLAN.__dict__, "n": 2}), out, runner=FakeTrial(), progress=False)
    with pytest.raises(SweepError, match="holds another sweep.*seed"):
        run_sweep(SweepPlan(**{**PLAN.__dict__, "n": 2, "seed": 99}), out, runner=FakeTrial(),
                  progress=False)
    with pytest.raises(SweepError, match="--workers"):
        run_sweep(PLAN, out, runner=FakeTrial(), workers=0, progress=False)


def test_workers_keep_stdout_clean_for_json(tmp_path, capfd):
    run_sweep(SweepPlan(**{**PLAN.__dict__, "n": 2}), tmp_path / "s",
              runner=FakeTrial(banner=True), progress=False)
    captured = capfd.readouterr()
    assert "banner" not in captured.out and "banner on stdout" in captured.err


def test_ray_missing_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(SweepError, match=r"pip install 'snapsense\[cluster\]'"):
        run_sweep(PLAN, tmp_path / "s", runner=FakeTrial(), backend="ray", progress=False)


DRIVER = textwrap.dedent("""
    import sys
    sys.path.insert(0, {root!r})
    from pivot.sweep import SweepInterrupted, SweepPlan, run_sweep
    from tests.pivot.test_sweep import FakeTrial, PLAN
    plan = SweepPlan(**{{**PLAN.__dict__, "n": 16}})
    try:
        run_sweep(plan, sys.argv[1], runner=FakeTrial(delay_s=float(sys.argv[2])), workers=2,
                  progress=False)
    except SweepInterrupted:
        sys.exit(130)
""")


def _start_driver(out: Path, delay_s: float) -> subprocess.Popen:
    code = DRIVER.format(root=str(REPO_ROOT))
    return subprocess.Popen([sys.executable, "-c", code, str(out), str(delay_s)],
                            start_new_session=True, cwd=REPO_ROOT)


def _wait_for_trials(out: Path, count: int, proc: subprocess.Popen, timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while len(list(out.glob("trial_*"))) < count:
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        assert time.monotonic() < deadline
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["ctrl-c", "kill-9"])
def test_interrupted_sweep_loses_nothing_finished_and_resumes(tmp_path, sig):
    reference = tmp_path / "ref"
    run_sweep(SweepPlan(**{**PLAN.__dict__, "n": 16}), reference, runner=FakeTrial(), workers=2,
              progress=False)
    out = tmp_path / "s"
    proc = _start_driver(out, delay_s=0.4)
    _wait_for_trials(out, 3, proc)
    os.killpg(proc.pid, sig)  # the whole process group, as a terminal's Ctrl-C does
    rc = proc.wait(timeout=60)
    assert rc == (130 if sig == signal.SIGINT else -signal.SIGKILL)
    finished = sorted(p.name for p in out.glob("trial_*"))
    assert 3 <= len(finished) < 16
    ref_bytes = trial_bytes(reference)
    got = trial_bytes(out)
    # every trial folder present is complete and exactly the reference's
    assert got == {k: v for k, v in ref_bytes.items() if k.split("/")[0] in finished}
    if sig == signal.SIGINT:  # the driver rewrote the manifest on its way out
        assert [r["trial_id"] for r in manifest_rows(out)] == finished
    resumed = run_sweep(SweepPlan(**{**PLAN.__dict__, "n": 16}), out, runner=FakeTrial(),
                        workers=2, progress=False)
    assert resumed.n_skipped == len(finished) and resumed.n_ran == 16 - len(finished)
    assert manifest_rows(out) == manifest_rows(reference)
    assert trial_bytes(out) == ref_bytes
    assert not any((out / ".partial").iterdir())


def test_real_pivot_trials_identical_whatever_the_workers(tmp_path):
    pytest.importorskip("pivot.trial")
    from pivot.sweep import PivotTrialRunner

    plan = SweepPlan(n=3, mode="grid", dx_range_m=(0.0, 0.004), seed=11)
    runner = PivotTrialRunner(max_time_s=1.5)  # short: the Approach only
    one = run_sweep(plan, tmp_path / "w1", runner=runner, workers=1, progress=False)
    two = run_sweep(plan, tmp_path / "w2", runner=runner, workers=2, progress=False)
    assert one.n_crashed == two.n_crashed == 0 and one.n_finished == 3
    assert manifest_rows(tmp_path / "w1") == manifest_rows(tmp_path / "w2")
    got = trial_bytes(tmp_path / "w1")
    assert got == trial_bytes(tmp_path / "w2")
    assert {"R_Torques.dat", "R_State.dat", "trial.json"} <= {k.split("/")[1] for k in got}
    for row in manifest_rows(tmp_path / "w1"):
        trial = json.loads((tmp_path / "w1" / row["trial_id"] / "trial.json").read_text())
        assert row["outcome"] == trial["outcome"] and int(row["seed"]) == trial["seed"]
        assert float(row["dx_m"]) == trial["deviations"]["dx_m"]
        n_hooks = len(trial["ground_truth"]["hooks"])
        assert n_hooks > 0 and sum(k.startswith("engaged_") for k in row) == n_hooks


@pytest.mark.slow
def test_full_real_trials_identical_whatever_the_workers(tmp_path):
    pytest.importorskip("pivot.trial")
    plan = SweepPlan(n=4, mode="grid", dx_range_m=(0.0, 0.012), seed=5)
    run_sweep(plan, tmp_path / "w1", workers=1, progress=False)
    run_sweep(plan, tmp_path / "w2", workers=2, progress=False)
    rows = manifest_rows(tmp_path / "w1")
    assert [r["status"] for r in rows] == ["ok"] * 4
    assert rows == manifest_rows(tmp_path / "w2")
    assert trial_bytes(tmp_path / "w1") == trial_bytes(tmp_path / "w2")


@pytest.mark.ray
def test_ray_backend_gives_the_local_manifest(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        summary = run_sweep(PLAN, tmp_path / "ray", runner=FakeTrial(crash_ids=(4,)),
                            backend="ray", progress=False)
    finally:
        ray.shutdown()
    run_sweep(PLAN, tmp_path / "local", runner=FakeTrial(crash_ids=(4,)), progress=False)
    assert summary.n_finished == 7 and summary.n_crashed == 1
    assert manifest_rows(tmp_path / "ray") == manifest_rows(tmp_path / "local")
    assert trial_bytes(tmp_path / "ray") == trial_bytes(tmp_path / "local")
    # resume on Ray, which run_sweep now starts (2 CPUs) and stops itself: the crash is retried
    resumed = run_sweep(PLAN, tmp_path / "ray", runner=FakeTrial(), backend="ray", workers=2,
                        progress=False)
    assert resumed.n_ran == 1 and resumed.n_crashed == 0 and not ray.is_initialized()
    run_sweep(PLAN, tmp_path / "clean", runner=FakeTrial(), progress=False)
    assert manifest_rows(tmp_path / "ray") == manifest_rows(tmp_path / "clean")


def _sweep_cli(argv: list[str]) -> int:
    import argparse

    from pivot.sweep import add_sweep_arguments, sweep_command

    parser = argparse.ArgumentParser(prog="snapsense sweep")
    add_sweep_arguments(parser)
    return sweep_command(parser.parse_args(argv))


@pytest.mark.parametrize("argv, message", [
    (["--n", "4", "--dx-range", "0.01", "0"], "--dx-range needs A <= B"),
    (["--n", "0"], "--n must be at least 1"),
    (["--n", "4", "--dyaw-range", "0", "2.0"], "dyaw_rad"),
    (["--n", "4", "--profile", "nonesuch"], "--profile nonesuch"),
    (["--n", "4", "--workers", "0"], "--workers"),
    (["--n", "4", "--ray-address", "auto"], "--ray-address needs --backend ray"),
])
def test_sweep_command_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    assert _sweep_cli(["--out", str(tmp_path / "s"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not list((tmp_path).glob("s/trial_*"))


def test_sweep_json_records_a_non_default_profile_and_a_rerun_with_another_is_refused(tmp_path):
    from pivot.sweep import PivotTrialRunner

    assert PivotTrialRunner().strategy() is None
    assert PivotTrialRunner(profile="paper-pull-test").strategy() == {
        "profile": "paper-pull-test"}
    both = PivotTrialRunner(profile="paper-pull-test", recover=True).strategy()
    assert both["profile"] == "paper-pull-test" and both["recover"] is True
    out = tmp_path / "s"
    plan = SweepPlan(**{**PLAN.__dict__, "n": 2})
    pulled = SweepPlan(**{**plan.__dict__, "strategy": {"profile": "paper-pull-test"}})
    run_sweep(pulled, out, runner=FakeTrial(), progress=False)
    assert json.loads((out / "sweep.json").read_text())["strategy"] == {
        "profile": "paper-pull-test"}
    with pytest.raises(SweepError, match="holds another sweep"):
        run_sweep(plan, out, runner=FakeTrial(), progress=False)
