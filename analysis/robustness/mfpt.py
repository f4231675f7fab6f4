"""Mean first passage time on random terrain (Byl and Tedrake, IJRR 28(8), 2009).

The MuJoCo stride map with a random ground height per stride is a Markov chain with an
absorbing failure state; its mean first passage time (MFPT) is the expected number of strides
before absorption.

**Terrain**: at each stride's CoM apex the ground under the tiptoe is set to a new height
h_k ~ N(0, spread^2), independent per stride (``numpy.random.default_rng(seed)``, one stream
for all episodes in order), for good: the step met at stride k is h_k - h_(k-1), of standard
deviation sqrt(2) x spread. Touchdown is located at z_A = h_k
(:attr:`mjhop.sim.Simulator.ground_height`); the controller is not told (E keeps its zero at
z = 0). **Failure**: a fall of the simulator, or a tiptoe at or below the new ground at the apex
(a trip).

**Estimate**: episodes start on the gait x* and run until a failure or ``max_strides``. For
strides that fail independently with a constant probability p (the chain's quasi-stationary
regime, Byl and Tedrake's metastability) the lifetimes are geometric, and with censored
episodes the maximum-likelihood p is failures / strides taken (every stride of every episode);
MFPT = 1 / p. Its 95 % interval is the exact Poisson one for the failure count over that
exposure (Garwood: chi-square quantiles). Byl and Tedrake obtain the same quantity from a meshed
chain's second eigenvalue, 1 / (1 - lambda_2); a 9-dimensional section is sampled here instead of
meshed.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
import scipy.stats

from mjhop.analysis.maps.reference import dynamics as dy
from mjhop.analysis.robustness.disturbances import Gait, Tripped, move_ground, to_apex

#: Default terrain spread (m), episodes and their length (strides).
SPREAD, EPISODES, MAX_STRIDES = 0.015, 40, 100


Failure = tuple[int, str]


def episode(
    gait: Gait, spread: float, rng: np.random.Generator, max_strides: int
) -> Failure | None:
    """One episode on random terrain from x*: the stride (1-based) that fails and how.

    Parameters
    ----------
    gait
        The MuJoCo gait (its gains, v_d and lift-off state x*).
    spread
        The standard deviation of the ground height (m).
    rng
        The generator of the ground heights (advanced by one draw per stride).
    max_strides
        The episode's length (strides).

    Returns
    -------
    Failure or None
        (the failing stride, 1-based; a fall's kind, or ``tripped``), or None if
        ``max_strides`` strides survive.
    """
    sim = gait.simulator()
    rc = dy.RodChain.from_params(sim.params)
    for k in range(1, max_strides + 1):
        h = spread * float(rng.standard_normal())
        if to_apex(sim, rc) is not None:  # a fall on the way up
            return k, sim.fall.kind if sim.fall is not None else "an event before the apex"
        try:
            move_ground(sim, h)
        except Tripped:
            return k, "tripped"  # the new ground is above the tiptoe
        fall = sim.run(1).fall
        if fall is not None:
            return k, fall.kind
    return None


def rate_interval(failures: int, strides: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Garwood) interval of a Poisson rate per stride.

    Parameters
    ----------
    failures
        The failure count.
    strides
        The exposure: the strides taken.
    level
        The confidence level.

    Returns
    -------
    tuple[float, float]
        The rate's lower and upper ends (per stride; the lower is 0 with no failure).
    """
    a = (1.0 - level) / 2.0
    lo = 0.0 if failures == 0 else scipy.stats.chi2.ppf(a, 2 * failures) / (2 * strides)
    hi = scipy.stats.chi2.ppf(1.0 - a, 2 * failures + 2) / (2 * strides)
    return float(lo), float(hi)


def estimate(lifetimes: list[int | None], max_strides: int) -> dict[str, Any]:
    """MFPT from episode lifetimes, with its 95 % interval.

    Parameters
    ----------
    lifetimes
        Per episode, the stride that failed (None: survived ``max_strides``).
    max_strides
        The episodes' length (strides).

    Returns
    -------
    dict[str, Any]
        ``episodes``, ``failures``, ``strides`` (taken), ``mfpt`` (strides; None when nothing
        failed: the interval's lower end is then a bound), ``interval`` ([lower, upper] in
        strides, upper None when nothing failed) and ``lifetimes``.
    """
    failures = sum(t is not None for t in lifetimes)
    strides = sum(max_strides if t is None else t for t in lifetimes)
    lo, hi = rate_interval(failures, strides)
    return {
        "episodes": len(lifetimes),
        "failures": failures,
        "strides": strides,
        "mfpt": strides / failures if failures else None,
        "interval": [1.0 / hi, 1.0 / lo if lo > 0 else None],
        "lifetimes": lifetimes,
    }


def mfpt(
    gait: Gait,
    spread: float = SPREAD,
    episodes: int = EPISODES,
    max_strides: int = MAX_STRIDES,
    seed: int = 0,
) -> dict[str, Any]:
    """The MFPT of the gait on random terrain (see the module docstring).

    Parameters
    ----------
    gait
        The MuJoCo gait the episodes start on.
    spread
        The standard deviation of the ground height (m).
    episodes
        The number of episodes.
    max_strides
        Each episode's length (strides).
    seed
        The seed of the terrain's random stream.

    Returns
    -------
    dict[str, Any]
        ``spread``, ``seed``, ``max_strides``, ``by_kind`` (failure kind -> count) and the
        entries of :func:`estimate`.

    Raises
    ------
    ValueError
        If ``spread`` is not finite and positive, or ``episodes`` or ``max_strides`` is below 1.
    """
    if not (np.isfinite(spread) and spread > 0) or episodes < 1 or max_strides < 1:
        raise ValueError(f"spread={spread!r} m, episodes={episodes}, max_strides={max_strides}: "
                         "need a spread > 0 and at least one episode of one stride")  # fmt: skip
    rng = np.random.default_rng(seed)
    ends = [episode(gait, spread, rng, max_strides) for _ in range(episodes)]
    kinds = Counter(end[1] for end in ends if end is not None)
    return {"spread": spread, "seed": seed, "max_strides": max_strides, "by_kind": dict(kinds),
            **estimate([None if end is None else end[0] for end in ends], max_strides)}  # fmt: skip
