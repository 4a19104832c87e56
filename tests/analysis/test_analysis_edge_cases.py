"""Edge cases of the study statistics: infinite values and bad counts refused naming their rows,
printed numbers rounded as R prints them, no "-0.00"."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.crossover import attempts_gee, crossover_mixed_model
from analysis.formatting import num, pval
from analysis.paired import compare_methods
from analysis.stats import (
    cohen_dz_ci,
    cronbach_alpha,
    paired_ttest,
    shapiro_wilk,
    wilcoxon_signed_rank,
)

HERE = Path(__file__).parent


def test_an_infinite_value_is_refused_naming_its_row_not_dropped() -> None:
    x = [1.0, 2.0, math.inf, 4.0, 5.0]
    y = [2.0, 2.5, 3.0, 5.0, 7.0]
    for result in (paired_ttest(x, y), wilcoxon_signed_rank(x, y)):
        assert not result.ok and result.message == "non-finite value(s) refused: row 2 (x = inf)"
    d = np.array(x) - np.array(y)
    assert shapiro_wilk(d).message == "non-finite value(s) refused: row 2 (d = inf)"
    assert "row 2 (d = inf)" in cohen_dz_ci(d).message
    # a missing value (NaN) is still a missing value: the pair is dropped (R's complete cases)
    r = paired_ttest([1.0, 2.0, math.nan, 4.0, 5.0], y)
    assert r.ok and r.n == 4
    items = pd.DataFrame({"a": [1, 2, 3, 4], "b": [2.0, -math.inf, 3, 5]}, index=[10, 11, 12, 13])
    assert cronbach_alpha(items).message == "non-finite value(s) refused: respondent 11 (b = -inf)"


def test_the_report_names_the_session_of_an_infinite_value() -> None:
    long = pd.DataFrame({
        "session_id": [1, 1, 2, 2, 3, 3, 4, 4],
        "method": ["pecan", "aprel"] * 4,
        "value": [1.0, 2.0, 1.5, 2.5, math.inf, 3.0, 1.0, 1.5],
    })
    _, (c,) = compare_methods(long, ["pecan", "aprel"])
    assert c.test.message == "non-finite value(s) refused: session 3 (x = inf)"
    assert c.wilcoxon.message == c.test.message and math.isnan(c.p_primary)


def test_models_refuse_infinite_values_and_non_counts_naming_rows() -> None:
    d = pd.read_csv(HERE / "crossover_fixture.csv")
    d.loc[3, "value"] = math.inf
    r = crossover_mixed_model(d, "pecan", "aprel")
    assert not r.ok and r.message == (
        "non-finite value(s) refused: participant P01, period 2 (value = inf)")
    t = pd.read_csv(HERE / "crossover_attempts_fixture.csv")
    negative = t.assign(attempts=t["attempts"].where(t.index != 5, -1))
    assert attempts_gee(negative, "pecan", "aprel").message == (
        "attempts must be counts (non-negative integers): participant P00, period 2 "
        "(attempts = -1)")
    fraction = t.assign(attempts=t["attempts"].astype(float).where(t.index != 0, 1.5))
    assert "participant P00, period 1 (attempts = 1.5)" in attempts_gee(
        fraction, "pecan", "aprel").message
    infinite = t.assign(attempts=t["attempts"].astype(float).where(t.index != 0, math.inf))
    assert "non-finite" in attempts_gee(infinite, "pecan", "aprel").message


def test_printed_numbers_round_as_r_prints_them() -> None:
    # R 4.2.2: sprintf("%.2f", c(0.725, 0.745, 2.675, 1.005)) "0.72" "0.74" "2.67" "1.00";
    #          sprintf("%.3f", 0.0125) "0.013";
    #          sprintf("%.20f", mean(c(0.5, 0.75, 1, 0.75, 0.625))) "0.72499999999999997780"
    assert [num(v) for v in (0.725, 0.745, 2.675, 1.005)] == ["0.72", "0.74", "2.67", "1.00"]
    assert num(0.0125, 3) == "0.013"
    # here the same mean carries float noise (0.1 + 0.2 + 0.425 = 0.7250000000000001), which
    # f"{:.2f}" would print as 0.73; the report prints R's 0.72
    assert 0.1 + 0.2 + 0.425 != 0.725 and num(0.1 + 0.2 + 0.425) == "0.72"
    assert num(0.72500000001) == "0.73"  # a real difference is kept
    # no negative zero: R's round(-0.001, 2) is 0 (sprintf would give "-0.00")
    assert num(-0.001) == "0.00" and num(-0.0) == "0.00" and num(-0.004, 2) == "0.00"
    assert num(-0.005001) == "-0.01" and num(-1.5, 1) == "-1.5"
    assert pval(0.0495) == "0.050" and pval(0.0004) == "< 0.001"
