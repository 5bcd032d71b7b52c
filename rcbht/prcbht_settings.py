"""Settings of the probabilistic RCBHT, and the named profiles (spec §7, §9 rows 15-22).

A setting is plain frozen data: the filter variant, the key table, the SVL window, statistic
and alignment, the variance floor, the Mating cap and the training formulas' parameters.

Profiles:

* ``rcbht-2016`` (default): the code's filter (static prior, sticky per-LLB durations, one-sided
  normal tail), the code's key table with the running-max CT factor, SVL ``stat = max`` over
  L = 100 samples; tables trained with the shipped tables' conventions (grand-total transitions,
  diagonal = number of trials, ratio-of-means priors, population variance).
* ``paper-2012``: the paper's recursive filter with a Gaussian density on the observed LLB's
  cumulative duration, Table II keys, SVL ``stat = mean``, row-normalised transitions.
* ``shipped-2012``: the original's shipped tables (Appendix D) with the paper's recursive
  Gaussian filter, the code's key table and ``max`` over 100 samples: the setting that
  reproduces the paper's thresholds (~0.27 / 0.51 / 0.74) from seven training successes.
* ``cv``: chosen by cross-validation inside the training data (see :mod:`rcbht.prcbht`); its
  stored values are only the starting point.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

from rcbht.hlb_belief import HLB_METHODS, KEY_TABLES
from rcbht.llb_filter import FILTER_VARIANTS
from rcbht.svl import ALIGNMENTS, COMPARISONS, STATISTICS
from rcbht.training import TrainingParams

TABLE_SOURCES = ("train", "shipped")
DEFAULT_PROFILE = "rcbht-2016"


@dataclass(frozen=True)
class PRCBHTSettings:
    """Every free choice of the pRCBHT (defaults = ``rcbht-2016``)."""

    filter: str = "code"
    """``code`` (static prior, one-sided tail) or ``paper`` (recursive, Gaussian density)."""
    key_table: str = "code"
    """``code`` (KeyLLBLookUp.m) or ``paper`` (Table II)."""
    ct_running_max: bool = True
    """The code's CT factor (only a new running maximum counts)."""
    hlb_method: str = "sum"
    window: int = 100
    """Transitional window L in samples (thresholds, verdict, carried HLB maxima)."""
    statistic: str = "max"
    align: str = "per_state_end"
    comparison: str = ">="
    var_floor_s2: float = 2.5e-5
    """Variance floor of the Gaussian density [s^2] (= one 5 ms sample squared)."""
    mating_cap_s: float | None = 2.0
    """Mating is evaluated up to this many seconds after its start (None: to the data end)."""
    tables: str = "train"
    """``train`` (spec §7.2 formulas on the training trials) or ``shipped`` (Appendix D)."""
    shipped_variant: str = "rcbht-2016"
    """Which Prior Mating (Fy, PS) the shipped tables use (Appendix D.1)."""
    training: TrainingParams = field(default_factory=TrainingParams)
    taxonomy_profile: str = "rcbht-2016"
    """Profile of the taxonomy layers that produce the LLBs (:mod:`rcbht.profiles`)."""

    def __post_init__(self) -> None:
        checks = (("filter", self.filter, FILTER_VARIANTS), ("key_table", self.key_table,
                  tuple(KEY_TABLES)), ("hlb_method", self.hlb_method, HLB_METHODS),
                  ("statistic", self.statistic, STATISTICS), ("align", self.align, ALIGNMENTS),
                  ("comparison", self.comparison, COMPARISONS),
                  ("tables", self.tables, TABLE_SOURCES))
        for name, value, allowed in checks:
            if value not in allowed:
                raise ValueError(f"pRCBHT setting {name}={value!r}: expected one of {allowed}")
        if self.window < 1:
            raise ValueError(f"pRCBHT setting window={self.window}: must be >= 1 sample")
        if not self.var_floor_s2 > 0:
            raise ValueError(f"pRCBHT setting var_floor_s2={self.var_floor_s2}: must be > 0")
        if self.mating_cap_s is not None and not self.mating_cap_s > 0:
            raise ValueError(f"pRCBHT setting mating_cap_s={self.mating_cap_s}: must be > 0")

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> PRCBHTSettings:
        d = dict(d)
        d["training"] = TrainingParams(**d.get("training", {}))
        return cls(**d)

    def with_overrides(self, **kw) -> PRCBHTSettings:
        kw = {k: v for k, v in kw.items() if v is not None}
        return replace(self, **kw)


PROFILES: dict[str, PRCBHTSettings] = {
    "rcbht-2016": PRCBHTSettings(),
    "paper-2012": PRCBHTSettings(
        filter="paper", key_table="paper", ct_running_max=False, statistic="mean",
        shipped_variant="paper-2012", training=TrainingParams(transition_norm="per_row"),
        taxonomy_profile="paper-2012"),
    "shipped-2012": PRCBHTSettings(filter="paper", key_table="code", ct_running_max=True,
                                   statistic="max", tables="shipped"),
    "cv": PRCBHTSettings(),
}

CV_GRID: dict[str, tuple] = {
    "filter": FILTER_VARIANTS,
    "key_table": ("code", "paper"),
    "window": (50, 100, 200),
    "statistic": STATISTICS,
    "align": ("per_state_end", "per_state", "truncate_global"),
}
"""Parameters the ``cv`` profile chooses among (spec §7.5; the key table carries its CT rule)."""


def get_settings(profile: str) -> PRCBHTSettings:
    try:
        return PROFILES[profile]
    except KeyError:
        raise ValueError(f"unknown pRCBHT profile {profile!r}; choose one of "
                         f"{', '.join(PROFILES)}") from None
