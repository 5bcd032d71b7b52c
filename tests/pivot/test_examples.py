"""The examples run headless and end with a checked outcome (short, run in CI)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _load(name: str):
    path = EXAMPLES / f"{name}.py"
    if not path.is_file():
        pytest.skip(f"{path.name} not present")
    spec = importlib.util.spec_from_file_location(f"example_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_annular_snap_example_succeeds(tmp_path, capsys):
    mod = _load("annular_snap")
    assert mod.main(["--out", str(tmp_path / "annular")]) == 0
    out = capsys.readouterr().out
    assert "outcome (ground truth): SUCCESS" in out
    assert (tmp_path / "annular" / "R_Torques.dat").is_file()


def test_panda_snap_example_succeeds(tmp_path, capsys):
    """example-robot-data's Panda runs the same automaton, templates, references and
    thresholds (its own gains, the ``panda`` profile) and snaps the cover: all four hooks
    engaged (simulator ground truth), every Pivot state entered in order, logs written."""
    mod = _load("panda_snap")
    out_dir = tmp_path / "panda"
    assert mod.main(["--out", str(out_dir)]) == 0
    out = capsys.readouterr().out
    assert "outcome (ground truth): SUCCESS" in out
    assert "hooks engaged 4/4" in out
    meta = json.loads((out_dir / "trial.json").read_text())
    assert meta["outcome"] == "success" and meta["failed_state"] is None
    assert meta["ground_truth"]["engaged"] is True
    assert meta["profile"] == "panda"
    times = meta["state_times_s"]
    assert sorted(times, key=times.get) == ["Approach", "Rotation", "Snap", "Mating"]
    assert len(meta["profile_parameters"]["initial_posture"]) == 7  # the Panda's joints
