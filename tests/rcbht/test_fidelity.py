"""The fidelity library: rasterised label agreement, segment identity, the check registry."""

from __future__ import annotations

import numpy as np
import pytest

from rcbht.fidelity import (
    CHECKS,
    LayerCheck,
    Score,
    duration_agreement,
    format_report,
    main,
    parse_blocks,
    raster,
    register,
    run,
    segments_identical,
)


def test_raster_later_records_override():
    grid = raster(np.array([1, 2]), np.array([0.0, 0.002]), np.array([0.004, 0.003]), 6)
    assert grid.tolist() == [1, 1, 2, 1, 0, 0]


def test_duration_agreement():
    ours = (np.array([1, 2]), np.array([0.0, 0.5]), np.array([0.5, 1.0]))
    ref = (np.array([1, 3]), np.array([0.0, 0.6]), np.array([0.6, 1.0]))
    agree, covered = duration_agreement(ours, ref)
    assert covered == 1000 and agree == 500  # [0, 0.5) agrees; [0.5, 1.0) does not
    assert duration_agreement(ref, ref) == (1000, 1000)


def test_segments_identical_names_the_difference():
    a = np.array([[1.0, 2, 0, 0, 0.1, 5, 3], [1, 2, 0, 0.1, 0.2, 5, 3]])
    assert segments_identical(a, a.copy()) is None
    b = a.copy()
    b[1, 0] += 4e-6
    assert segments_identical(a, b) is None  # values to 1e-5
    b[1, 0] += 2e-5
    assert "values" in segments_identical(a, b)
    b = a.copy()
    b[1, 6] = 2
    assert "label of segment 2" in segments_identical(a, b)
    assert "1 segments vs 2" in segments_identical(a[:1], a)
    b = a.copy()
    b[0, 4] = b[1, 3] = 0.1 + 5e-9  # a boundary off by more than the 1e-9 stage tolerance
    assert "boundary of segment 1" in segments_identical(a, b)


def test_parse_blocks():
    text = "Iteration : 2\nAverage   : 1.00000\n\nIteration : 3\nGrad Label: pimp  \n\n"
    assert parse_blocks(text) == [{"Iteration": "2", "Average": "1.00000"},
                                  {"Iteration": "3", "Grad Label": "pimp"}]


def test_register_replaces_a_row_and_report_formats():
    before = list(CHECKS)
    try:
        row = register(LayerCheck("demo", "rcbht_octave", "trials", lambda ctx: Score(1, 1)))
        register(LayerCheck("demo", "rcbht_octave", "trials", None, unavailable="n/a here"))
        assert sum(c.layer == "demo" for c in CHECKS) == 1 and row not in CHECKS
    finally:
        CHECKS[:] = before


def test_main_rejects_missing_folder(tmp_path, capsys):
    assert main([str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err


@pytest.mark.shared
def test_run_on_a_few_trials(shared_data):
    mine = [c for c in CHECKS if c.layer.startswith(("segments", "MC "))]
    rows = run(shared_data, limit=2, checks=mine, progress=False)
    text = format_report(rows)
    assert "segments (trials identical, all stages)" in text and "n/a" in text
    for r in rows:
        if r.check.score is not None:
            assert r.n_trials == 2 and r.score.ratio == 1.0 and r.passed
