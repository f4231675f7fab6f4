"""mjhop.analysis.robustness.mfpt: the MFPT estimator on lifetimes of known law, its exact Poisson
interval against scipy's Poisson tails, and the MuJoCo episodes' determinism under a seed."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from mjhop.analysis.robustness import mfpt as mf
from mjhop.analysis.robustness.disturbances import Gait, mujoco_gait
from mjhop.params import Gains


def test_the_estimate_recovers_a_known_failure_rate() -> None:
    """Geometric lifetimes, p = 0.05 per stride (MFPT 20), censored at 30 strides: the estimate
    is within 4 of its standard errors (1 / sqrt(failures), relative) and its interval holds
    20."""
    rng = np.random.default_rng(7)
    raw = rng.geometric(0.05, size=400)
    lifetimes = [int(t) if t <= 30 else None for t in raw]
    est = mf.estimate(lifetimes, 30)
    assert est["failures"] == sum(t <= 30 for t in raw)
    assert abs(est["mfpt"] / 20.0 - 1.0) < 4.0 / math.sqrt(est["failures"])
    lo, hi = est["interval"]
    assert lo < 20.0 < hi


@pytest.mark.parametrize(("failures", "strides"), [(0, 500), (1, 100), (12, 900)])
def test_rate_interval_is_the_exact_poisson_one(failures: int, strides: int) -> None:
    """At the lower end P(X >= failures) = 2.5 %, at the upper end P(X <= failures) = 2.5 %
    (scipy's Poisson tails; agreement 1e-9, the chi-square quantiles' accuracy with a 100x
    margin over the measured 1e-11)."""
    lo, hi = mf.rate_interval(failures, strides)
    assert scipy.stats.poisson.cdf(failures, hi * strides) == pytest.approx(0.025, abs=1e-9)
    if failures:
        upper_tail = scipy.stats.poisson.sf(failures - 1, lo * strides)
        assert upper_tail == pytest.approx(0.025, abs=1e-9)
    else:
        assert lo == 0.0


@pytest.mark.slow
def test_episodes_are_deterministic_under_a_seed_and_fail_on_rough_terrain() -> None:
    """Case A on 3 cm terrain: the same seed gives the same lifetimes; they fail (the 2 cm
    step up the gait does not return from, met several times)."""
    gait = mujoco_gait(Gains(), 0.5)
    runs = [mf.mfpt(gait, 0.03, episodes=2, max_strides=25, seed=3) for _ in range(2)]
    assert runs[0] == runs[1]
    assert runs[0]["failures"] >= 1


def test_bad_terrain_is_an_error_naming_it() -> None:
    gait = Gait(Gains(), 0.5, np.zeros(13), 0.26)
    with pytest.raises(ValueError, match="spread=-0.01"):
        mf.mfpt(gait, -0.01)
