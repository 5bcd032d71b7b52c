"""Annular snap template (round cap, continuous ring bead) through the shared generator."""

from __future__ import annotations

import pytest

from robots.annular import AnnularCapParams
from robots.snaps import SnapParameterError
from robots.trials import StraightInsertion, insertion_signature, run_straight_insertion
from robots.world import SnapWorld


@pytest.fixture(scope="module")
def world():
    w = SnapWorld(AnnularCapParams())
    yield w
    w.close()


def test_ring_snaps_and_engages(world):
    world.reset(0)
    log = run_straight_insertion(world, StraightInsertion(start_height_m=0.007, hold_s=0.2))
    s = insertion_signature(log)
    assert s["engaged_final"] and s["released"]
    assert s["peak_N"] > 5.0 and s["crest_drop_N_per_s"] > 1000.0
    assert len(world.ground_truth().hooks) == 12


def test_ring_offset_jams(world):
    world.reset(0)
    log = run_straight_insertion(world, StraightInsertion(offset_m=(-0.003, 0.0),
                                                          start_height_m=0.007, hold_s=0.1))
    s = insertion_signature(log)
    assert not s["engaged_final"] and s["seat_gap_final_m"] > 1e-3


@pytest.mark.parametrize("kw, name", [({"segments": 5}, "segments"),
                                      ({"groove_depth_mm": 0.2}, "groove_depth_mm"),
                                      ({"ring_stiffness_N_per_mm": -3.0}, "ring_stiffness")])
def test_bad_ring_parameters(kw, name):
    with pytest.raises(SnapParameterError, match=f"^{name}"):
        AnnularCapParams(**kw).validate()
