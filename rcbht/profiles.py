"""Profiles: every constant of the taxonomy, grouped per layer.

Two profiles ship (spec §8, §9, Appendix C, Appendix E):

* ``rcbht-2016`` (default): the original MATLAB code at its last commit, the code the Octave
  oracle ran, quirks included (Appendix E), for the HIRO side-approach strategies.
* ``paper-2012``: the paper's thresholds and rules where the spec gives them, with the
  original's known bugs fixed where the spec names a fix.

A profile is plain frozen data. Layer code reads its constants from here and holds none of its
own. To add a layer's parameter group, define its frozen dataclass, add one field to
:class:`Profile` and one entry to each builder in ``_PROFILES``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

AXES: tuple[str, ...] = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
"""Axis names in data-column order (columns 2..7 of the wrench file); Mx..Mz are moments."""


@dataclass(frozen=True)
class GradientThresholds:
    """The eight gradient class bounds in units/s (N/s on force axes, Nm/s on moment axes)."""

    pimp: float
    bpos: float
    mpos: float
    spos: float
    sneg: float
    mneg: float
    bneg: float
    nimp: float

    @classmethod
    def symmetric(cls, pimp: float, bpos: float, mpos: float, spos: float) -> GradientThresholds:
        """Negative bounds mirror the positive ones (the uncalibrated case, spec §3.4)."""
        return cls(pimp, bpos, mpos, spos, -spos, -mpos, -bpos, -pimp)

    @classmethod
    def spectrum(cls, pimp: float, spos: float) -> GradientThresholds:
        """The original's ``computeGradientSpectrum(pimp, spos)``: three even steps (spec §3.4)."""
        p = (pimp - spos) / 3.0
        nimp = -pimp
        n = (nimp + spos) / 3.0
        return cls(
            pimp, pimp - p, pimp - 2.0 * p, pimp - 3.0 * p,
            nimp - 3.0 * n, nimp - 2.0 * n, nimp - n, nimp,
        )

    def scaled(self, divisor: float) -> GradientThresholds:
        """All eight bounds divided by ``divisor`` (moment-axis scaling)."""
        return GradientThresholds(*(v / divisor for v in self.as_tuple()))

    def as_tuple(self) -> tuple[float, ...]:
        """(pimp, bpos, mpos, spos, sneg, mneg, bneg, nimp), the calibration-file order."""
        return (self.pimp, self.bpos, self.mpos, self.spos,
                self.sneg, self.mneg, self.bneg, self.nimp)


@dataclass(frozen=True)
class PrimitiveParams:
    """Primitive layer: segmentation, statistics, gradient classes, clean-up (spec §2.4, §3)."""

    window_length: int = 5
    """Samples added to the regression window per step (W)."""
    fit_threshold: float = 0.90
    """A window grows while R² > this (strict)."""
    ss_resid_floor: float = 1e-4
    """SSresid below this is set to 0 (units²; spec §3.2, E-8)."""
    ss_total_floor: float = 1e-4
    """SStotal below this is set to 0."""
    zero_length_finish_divisor: float = 20.0
    """A segment with Start == Finish gets Finish += Finish / this (spec §3.2 note 4)."""
    thresholds: GradientThresholds = field(
        default_factory=lambda: GradientThresholds.symmetric(70.0, 46.0, 23.0, 1.0))
    """Uncalibrated gradient thresholds (HIRO: 70/46/23/1)."""
    moment_scale_below_domain: float | None = 1.9
    """Moment axes whose domain is below this get thresholds ÷ ``moment_scale_divisor``;
    None disables the scaling."""
    moment_scale_divisor: float = 10.0
    calibrated_thresholds: tuple[tuple[str, GradientThresholds], ...] | None = None
    """Per-axis thresholds from a ``gradClassFolder/<Axis>.dat`` (see :func:`with_calibration`)."""
    calibrated_small_domain: float = 1.9
    """Calibrated branch: any axis with domain below this uses pimp ÷ divisor + spectrum."""
    calibrated_divisor: float = 10.0
    nimp_inclusive: bool = False
    """False (original, E-9): a slope exactly equal to nimp has no label and is an error.
    True: slope <= nimp is nimp."""
    domain_rank: int = 4
    """Axis domain uses the k-th smallest and k-th largest sample (spec §2.4)."""
    domain_margin: float = 0.02
    """Axis domain margin: TL = y + m·y, BL = x − m·x."""
    cleanup_length_ratio: float = 5.0
    """P2: duration ratio beyond which the shorter primitive is absorbed."""
    cleanup_amplitude_ratio: float = 2.0
    """P2: amplitudes must agree within this factor."""
    merge_divides_by_run_length: bool = False
    """P1 run of k+1 primitives: False reproduces the original's sum / k (E-11); True = mean."""


@dataclass(frozen=True)
class CompositionParams:
    """Motion-composition layer: pairing, Table I, clean-up passes C0-C7 (spec §4)."""

    pair_amplitude_ratio: float = 2.0
    """Pair accepted iff amplitude ratio in [1/r, r] ..."""
    pair_length_ratio: float = 5.0
    """... and duration ratio in [1/r, r]."""
    table: str = "rcbht-2016"
    """Table I variant: "rcbht-2016" (§4.3, as coded) or "paper-2012" (the paper's Table I)."""
    cleanup_cycles: int = 4
    amp_window_ad_id: float = 0.50
    mag_window_ad_id: float = 0.50
    amp_window_ikd: float = 1.50
    mag_window_ikd: float = 1.00
    amp_window_pc_nc: float = 0.1
    cleanup_length_ratio: float = 5.0
    """C3/C4 duration ratio and also (as coded, E-50) their amplitude gate."""
    sim_time_step: float = 0.002
    """C1: T1E = midpoint − this."""
    repeat_t2s_offset: float = 0.001
    """C1: T2S = T1E + this."""
    amplitude_context: str = "rcbht-2016"
    """C7 rule: "rcbht-2016" merges i/k, k/i, d/k, k/d, d/i, i/d into k; "paper-2012" merges
    i-d into a, i-k into i and d-k into d."""


@dataclass(frozen=True)
class BehaviourParams:
    """Low-level behaviour layer: composition rules, refinement R1-R6 (spec §5, §9 rows 9-12)."""

    time_thresh_s: float = 0.10
    """An MC lasting >= this (s) sets the never-reset timeCheckFlag (§5.1, E-23)."""
    adjust_lookahead_s: float = 0.1
    """An ``a`` lasting > this (s) only looks at the next MC for its partner; shorter ones also
    look two MCs ahead (E-24)."""
    increase_llb: str = "PS"
    """LLB of increase MCs: "PS" as coded since 1ff3b7f (E-25); the paper says pull ("PL")."""
    decrease_llb: str = "PL"
    adjust_self_pairing: bool = True
    """The last ``a`` pairs with itself and becomes SH (E-24)."""
    refinement_cycles: int = 5
    length_ratio: float = 5.0
    """R1: duration ratio to absorb, and amplitude ratio beyond which R1 stops."""
    amp_window_align_ps_pl: float = 0.5
    mag_window_align_ps_pl: float = 1.0
    amp_window_ps_pl: float = 1.5
    mag_window_ps_pl: float = 1.0
    amp_window_fix: float = 0.75
    mag_window_fix: float = 0.75
    r1_mode: str = "code"
    """"code": R1 as coded (early exits; a 0/Inf amplitude ratio, where the original hangs,
    raises); "paper": every non-contact pair examined, 0/Inf ratios skip the pair."""
    r5_both_orders: bool = False
    """R5 also merges PS/PL followed by AL/SH (the paper; the code's reverse test is dead)."""
    r6_enabled: bool = True
    """R6 (FX next to PS/PL/AL/SH -> FX) exists only in the code."""
    r2_magnitude_test: bool = False
    """R2's second test on AVG_MAG_VAL; the code tests AVG_AMP_VAL twice (E-28)."""
    merge_keeps_mc_labels: bool = False
    """A refinement merge keeps the MC labels (mc1 of the first, mc2 of the second row) and
    takes rmsVal2 from the second row; the code writes the LLB code into mc1/mc2 (E-27) and
    keeps the first row's rmsVal2 (E-30)."""


@dataclass(frozen=True)
class HLBParams:
    """High-level behaviour layer: key LLBs per state (spec §6, §9 row 13)."""

    key_llbs: tuple[tuple[str, tuple[tuple[str, tuple[str, ...]], ...]], ...] = (
        ("Rotation", (("Fx", ("FX",)), ("My", ("FX",)))),
        ("Snap", (("Fx", ("CT",)), ("My", ("CT",)))),
        ("Mating", tuple((a, ("FX", "AL")) for a in AXES)),
    )
    """Per state: ((axis, allowed LLBs), ...); the state's HLB is 1 iff every listed axis holds
    at least one allowed LLB in the state's interval.  Default: as coded (§6.2)."""
    stale_state_assignment: bool = True
    """True: the original's state indices are not reset between LLBs (E-33)."""


PAPER_TABLE_II: tuple[tuple[str, tuple[tuple[str, tuple[str, ...]], ...]], ...] = (
    ("Rotation", (("Fx", ("FX",)), ("Fz", ("FX",)), ("My", ("FX",)))),
    ("Snap", (("Fx", ("CT",)), ("My", ("CT",)))
     + tuple((a, ("AL", "FX")) for a in ("Fy", "Fz", "Mx", "Mz"))),
    ("Mating", tuple((a, ("FX",)) for a in AXES)),
)
"""The paper's Table II as key-LLB rules (used by ``paper-2012``)."""


@dataclass(frozen=True)
class Profile:
    """All constants of one variant of the taxonomy, one parameter group per layer."""

    name: str
    description: str
    primitives: PrimitiveParams = field(default_factory=PrimitiveParams)
    compositions: CompositionParams = field(default_factory=CompositionParams)
    behaviours: BehaviourParams = field(default_factory=BehaviourParams)
    hlb: HLBParams = field(default_factory=HLBParams)
    segments_writer_drops_first: bool = True
    """Reproduce E-1: a fresh ``Segement_<Axis>.txt`` lacks ``Iteration : 1`` (when the axis
    has more than one segment)."""

    def replace(self, **changes) -> Profile:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return replace(self, **changes)


def _rcbht_2016() -> Profile:
    return Profile(
        name="rcbht-2016",
        description="birlrobotics/RCBHT at 376737d (the Octave oracle), quirks included",
        primitives=PrimitiveParams(),
        compositions=CompositionParams(),
        behaviours=BehaviourParams(),
        hlb=HLBParams(),
        segments_writer_drops_first=True,
    )


def _paper_2012() -> Profile:
    return Profile(
        name="paper-2012",
        description="Rojas et al. 2012 thresholds and rules; the original's named bugs fixed",
        primitives=PrimitiveParams(
            thresholds=GradientThresholds.spectrum(1000.0, 2.0),
            moment_scale_below_domain=None,
            nimp_inclusive=True,
            merge_divides_by_run_length=True,
        ),
        compositions=CompositionParams(
            table="paper-2012",
            cleanup_cycles=3,
            amplitude_context="paper-2012",
        ),
        behaviours=BehaviourParams(
            increase_llb="PL", decrease_llb="PS", adjust_self_pairing=False,
            refinement_cycles=3, r1_mode="paper", r5_both_orders=True, r6_enabled=False,
            r2_magnitude_test=True, merge_keeps_mc_labels=True,
        ),
        hlb=HLBParams(key_llbs=PAPER_TABLE_II, stale_state_assignment=False),
        segments_writer_drops_first=False,
    )


_PROFILES = {"rcbht-2016": _rcbht_2016, "paper-2012": _paper_2012}
DEFAULT_PROFILE = "rcbht-2016"


def profile_names() -> tuple[str, ...]:
    """Names accepted by :func:`get_profile`."""
    return tuple(_PROFILES)


def get_profile(name: str = DEFAULT_PROFILE) -> Profile:
    """The named profile; ``ValueError`` listing the valid names for an unknown one."""
    try:
        return _PROFILES[name]()
    except KeyError:
        raise ValueError(
            f"unknown profile {name!r}; valid profiles: {', '.join(_PROFILES)}") from None


def read_calibration(folder: Path | str) -> tuple[tuple[str, GradientThresholds], ...]:
    """Read ``<folder>/<Axis>.dat`` (8 numbers, one per line: pimp bpos mpos spos sneg mneg bneg
    nimp) for every axis present, as the original's ``gradClassFolder`` (spec §3.4)."""
    folder = Path(folder)
    out = []
    for axis in AXES:
        path = folder / f"{axis}.dat"
        if not path.is_file():
            continue
        values = []
        for lineno, line in enumerate(path.read_text().splitlines(), 1):
            for token in line.split():
                try:
                    values.append(float(token))
                except ValueError:
                    raise ValueError(f"{path}:{lineno}: not a number: {token!r}") from None
        if len(values) != 8:
            raise ValueError(f"{path}: expected 8 thresholds, found {len(values)}")
        out.append((axis, GradientThresholds(*values)))
    return tuple(out)


def with_calibration(profile: Profile, folder: Path | str) -> Profile:
    """``profile`` using the calibrated gradient thresholds found in ``folder``."""
    calib = read_calibration(folder)
    return profile.replace(primitives=replace(profile.primitives, calibrated_thresholds=calib))


# Strategy categories of the original's ``strategySelector`` (spec §8); the data of this project
# are all "hiro" side-approach strategies, for which the profiles above hold as they are.
PA10_STRATEGIES = frozenset({"SIM_PA10_ONE_SL_SUCCESS", "SIM_PA10_ONE_PA_SUCCESS"})
PA_STRATEGIES = frozenset({"SIM_HIRO_ONE_PA_SUCCESS", "SIM_HIRO_ONE_PA_NOISE",
                           "SIM_PA10_ONE_PA_SUCCESS"})
HIRO_ERROR_STRATEGIES = frozenset({"SIM_HIRO_ONE_SA_FAILURE", "SIM_HIRO_TWO_SA_FAILURE"})
BAXTER_STRATEGIES = frozenset({"SIM_BAXTER_ONE_SA_SUCCESS", "SIM_BAXTER_ONE_SA_SUCCES",
                               "REAL_BAXTER_ONE_SA_SUCCESS", "REAL_BAXTER_ONE_SA_FAILURE"})


def for_strategy(profile: Profile, strategy: str) -> Profile:
    """``profile`` with the strategy-dependent constants of the original (spec §8) for the
    named strategy type, e.g. ``SIM_PA10_ONE_PA_SUCCESS``: PA strategies fit with R² > 0.70 and
    ``SIM_TIME_STEP`` 0.001; PA10 strategies use 1000/100/10/1 and no moment scaling; Baxter
    strategies no moment scaling; the two ``*_FAILURE`` strategies scale moment thresholds
    below a domain of 4.0. Other names (all HIRO side approach) leave the profile unchanged.
    Only the ``rcbht-2016`` profile follows the strategy; ``paper-2012`` is returned as is."""
    if profile.name != "rcbht-2016":
        return profile
    prim, comp = profile.primitives, profile.compositions
    if strategy in PA_STRATEGIES:
        prim = replace(prim, fit_threshold=0.70)
        comp = replace(comp, sim_time_step=0.001)
    if strategy in PA10_STRATEGIES:
        prim = replace(prim, thresholds=GradientThresholds.symmetric(1000.0, 100.0, 10.0, 1.0),
                       moment_scale_below_domain=None)
    elif strategy in BAXTER_STRATEGIES:
        prim = replace(prim, moment_scale_below_domain=None)
    elif strategy in HIRO_ERROR_STRATEGIES:
        prim = replace(prim, moment_scale_below_domain=4.0)
    return profile.replace(primitives=prim, compositions=comp)
