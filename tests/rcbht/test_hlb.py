"""High-level behaviours and the rule verdict (spec §6, §10.4, §10.5)."""

from __future__ import annotations

import numpy as np
import pytest

from rcbht import behaviours as B
from rcbht import hlb as H
from rcbht.profiles import get_profile
from rcbht.writers import format_hlbehaviors

from .test_behaviours import EXAMPLE_A_FINAL

P16 = get_profile("rcbht-2016").hlb
P12 = get_profile("paper-2012").hlb
SD_EXAMPLE = [0.0, 0.1, 0.25, 0.33, 0.395]


def llb(label, t0, t1, mc2=4):
    """One LLB row spanning [t0, t1] s."""
    return [B.LLB_CODES[label], 1, 1, 1, 1, 1, 1, 1, 1, 1, 4, mc2, t0, t1, t0, t1,
            (t0 + t1) / 2]


def axes(**per_axis):
    """Six LLB matrices; axes not given hold one FX over the whole example (a zero signal)."""
    default = np.array([llb("FX", 0.0, 0.395)])
    return [np.array(per_axis[a], dtype=float) if a in per_axis else default for a in H.AXES]


def test_example_a_hlb_vector_and_file():
    res = H.high_level_behaviours(axes(Fz=EXAMPLE_A_FINAL), SD_EXAMPLE, P16)
    assert res.vector == (1, 1, 0, 0)
    assert format_hlbehaviors(res.vector) == "1\t1\t0\t0\t"
    assert res.verdict == "failure" and res.failed_state == "Snap"
    # Mating fails because Fz holds only the CT there (its FX ends at 0.275 s)
    assert res.state_llbs["Mating"]["Fz"] == ["CT"]
    assert res.state_llbs["Rotation"]["Fz"] == ["FX"]


def test_example_b_hlb_vector():
    fz = [llb("AL", 0.0, 0.225, 10), llb("CT", 0.225, 0.3, 10), llb("FX", 0.3, 0.395)]
    res = H.high_level_behaviours(axes(Fz=fz), SD_EXAMPLE, P16)
    assert res.vector == (1, 1, 0, 1)
    assert format_hlbehaviors(res.vector) == "1\t1\t0\t1\t"


def test_all_key_llbs_present_is_success():
    ct = [llb("FX", 0.0, 0.25), llb("CT", 0.25, 0.33), llb("FX", 0.33, 0.395)]
    res = H.high_level_behaviours(axes(Fx=ct, My=ct), SD_EXAMPLE, P16)
    assert res.vector == (1, 1, 1, 1)
    assert res.success and res.verdict == "success" and res.failed_state is None


def test_boundary_time_belongs_to_the_later_state():
    # an LLB ending exactly at the Rotation start belongs to Approach and Rotation
    per_state = H.assign_to_states(axes(Fx=[llb("CT", 0.0, 0.1), llb("FX", 0.1, 0.395)]),
                                   SD_EXAMPLE)
    assert per_state[0][0] == [B.CT]
    assert per_state[1][0] == [B.CT, B.FX]


def test_state_times_beyond_the_data_leave_the_state_empty():
    sd = [0.0, 52.61, 3.41]  # state file [0, 52.61], data end 3.41 s (hiro_sim quirk 3)
    res = H.high_level_behaviours(axes(), sd, P16)
    assert res.vector == (1, 0)
    assert all(v == [] for v in res.state_llbs["Rotation"].values())
    assert res.failed_state == "Rotation" and not res.code_success


def test_unreached_states_fail_the_all_four_rule():
    res = H.high_level_behaviours(axes(), [0.0, 0.395], P16)
    assert res.vector == (1,)
    assert res.code_success  # the original's all(hlbehStruc)
    assert not res.success and res.failed_state == "Rotation"
    assert format_hlbehaviors((1, 1, 0, 1, 0)) == ""  # five states: the original writes nothing


def test_llb_before_the_first_state_errors_like_the_original_and_is_skipped_in_paper():
    sd = [0.172557, 73.815]  # REALS S-54: one line with two numbers
    with pytest.raises(H.HLBStateAssignmentError):
        H.high_level_behaviours(axes(), sd, P16)
    res = H.high_level_behaviours(axes(), sd, P12)
    assert res.vector == (1,)


def test_stale_state_indices_carry_over():
    # second LLB lies in no interval (starts before SD(1) is impossible here, so use an LLB
    # beyond the last state end): it inherits the previous LLB's states in the original
    sd = [0.0, 0.1, 0.2]
    fx = [llb("FX", 0.0, 0.05), llb("CT", 0.3, 0.4)]
    per_state = H.assign_to_states(axes(Fx=fx), sd, stale=True)
    assert per_state[0][0] == [B.FX, B.CT]
    per_state = H.assign_to_states(axes(Fx=fx), sd, stale=False)
    assert per_state[0][0] == [B.FX]


def test_paper_table_ii_needs_fz_fixed_in_rotation():
    al = [llb("AL", 0.0, 0.395)]
    assert H.high_level_behaviours(axes(Fz=al), SD_EXAMPLE, P16).vector[1] == 1
    assert H.high_level_behaviours(axes(Fz=al), SD_EXAMPLE, P12).vector[1] == 0


def test_wrong_axis_count():
    with pytest.raises(ValueError, match="6 LLB matrices"):
        H.high_level_behaviours(axes()[:5], SD_EXAMPLE, P16)
