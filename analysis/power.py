"""Sample size planning for paired comparisons (statsmodels `TTestPower`)."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

from analysis.stats import Checked


HUGE_EFFECT = 5.0  # d_z above which 2-10 participants suffice and the solver is unreliable


@dataclass(frozen=True)
class PairedPower(Checked):
    """Participants needed to detect `cohen_dz` with a two-tailed paired t-test."""

    cohen_dz: float
    power: float
    alpha: float
    n_exact: float
    n_required: int | None
    message: str | None = None


def _power_large_effect(solver, dz: float, n: int, alpha: float) -> float:  # noqa: ANN001
    """Two-tailed power at a large positive d_z; statsmodels returns NaN when the (negligible)
    lower rejection tail underflows in scipy's noncentral t, so fall back to the upper tail."""
    from scipy import stats

    achieved = float(solver.power(effect_size=dz, nobs=n, alpha=alpha, alternative="two-sided"))
    if math.isfinite(achieved):
        return achieved
    t_crit = stats.t.isf(alpha / 2, n - 1)
    return float(stats.nct.sf(t_crit, n - 1, dz * math.sqrt(n)))


def paired_sample_size(cohen_dz: float, power: float = 0.8, alpha: float = 0.05) -> PairedPower:
    """Participants (pairs) needed for `power` at effect size d_z, two-tailed, rounded up.

    Matches R's `pwr::pwr.t.test(d = dz, power = .8, type = "paired")`, n = 33.37 for d_z = 0.5.
    """
    from statsmodels.stats.power import TTestPower
    from statsmodels.tools import sm_exceptions  # noqa: F401  (registers its warning filters now)

    dz = abs(float(cohen_dz))
    if not math.isfinite(dz):
        return PairedPower(cohen_dz, power, alpha, float("nan"), None, "no valid effect size")
    if dz == 0.0:
        return PairedPower(cohen_dz, power, alpha, float("inf"), None, "observed effect is zero")
    solver = TTestPower()
    if dz >= HUGE_EFFECT:
        # the solver is unreliable here; search the few candidate n directly
        for n_small in range(2, 11):
            if _power_large_effect(solver, dz, n_small, alpha) >= power:
                return PairedPower(cohen_dz, power, alpha, float(n_small), n_small)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            n = float(
                solver.solve_power(effect_size=dz, alpha=alpha, power=power, alternative="two-sided")
            )
    except (ValueError, RuntimeError, ArithmeticError) as exc:  # solver failures
        return PairedPower(cohen_dz, power, alpha, float("nan"), None, f"power solver failed: {exc}")
    if not math.isfinite(n):
        return PairedPower(cohen_dz, power, alpha, n, None, "power solver did not converge")
    return PairedPower(cohen_dz, power, alpha, n, max(2, math.ceil(n)))
