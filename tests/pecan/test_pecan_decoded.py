"""Decoder-side metrics (`pecan.decoded`) on hand-built decoders with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from pecan.decoded import (
    decoded_metrics,
    decoded_metrics_from_styles,
    latent_grid,
    per_point_measure,
    reference_styles,
)

LOW, HIGH, TOL = np.array([40.0, 10.0]), np.array([100.0, 30.0]), np.array([15.0, 5.0])


def linear_style(z: np.ndarray) -> np.ndarray:
    """The style a perfect canonical space gives z in [-1, 1]^2 (km/h, ft)."""
    return LOW + (z + 1.0) / 2.0 * (HIGH - LOW)


def decoder(style_of_task):
    """A hand-built decoder: each 'trajectory' is 3 steps holding its style in every step."""

    def decode(z: np.ndarray) -> np.ndarray:
        styles = np.stack([style_of_task(k, z) for k in range(2)], axis=1)  # (M, 2, S)
        return np.repeat(styles[:, :, None, :], 3, axis=2)

    return decode


def read_style(states: np.ndarray, task: int) -> np.ndarray:
    return states[:, 0, :]


def test_a_perfectly_consistent_decoder_scores_one_everywhere() -> None:
    m = decoded_metrics(decoder(lambda k, z: linear_style(z)), read_style, 2, LOW, HIGH, TOL, style_dim=2)
    assert m.agreement == 1.0 and m.out_of_range == 0.0 and m.n_missing == 0
    assert m.monotonicity == pytest.approx((1.0, 1.0))
    assert m.line_monotone == (1.0, 1.0) and m.coverage == (1.0, 1.0)
    assert m.spread_median == (0.0, 0.0) and m.spread_p90 == (0.0, 0.0)


def test_a_task_swapped_decoder_scores_zero_agreement() -> None:
    # task 1 decodes the style of the opposite point: with a tolerance below the grid's step no
    # point of an even grid (no centre) agrees
    swapped = decoder(lambda k, z: linear_style(z if k == 0 else -z))
    m = decoded_metrics(swapped, read_style, 2, LOW, HIGH, [1.0, 1.0], style_dim=2, points_per_dim=8)
    assert m.agreement == 0.0
    # each task on its own is still a perfect (mirrored) space
    assert m.monotonicity == pytest.approx((1.0, 1.0), abs=0.01) and m.out_of_range == 0.0
    # the outer columns' speed spread is the whole range
    assert m.spread_p90[0] == pytest.approx(60.0)


def test_spread_agreement_and_range_on_known_offsets() -> None:
    # task 1 is 10 km/h faster (inside the 15 km/h tolerance) and 6 ft further (outside 5 ft)
    off = decoder(lambda k, z: linear_style(z) + (k * np.array([10.0, 6.0])))
    m = decoded_metrics(off, read_style, 2, LOW, HIGH, TOL, style_dim=2)
    assert m.agreement == 0.0
    assert m.spread_median == pytest.approx((10.0, 6.0))
    # task 1 reaches 110 km/h (inside 100 + 15) and 36 ft (outside 30 + 5) on the top gap row
    assert m.out_of_range == pytest.approx(9 / (81 * 2))
    ok = decoder(lambda k, z: linear_style(z) + (k * np.array([10.0, 4.0])))
    assert decoded_metrics(ok, read_style, 2, LOW, HIGH, TOL, style_dim=2).agreement == 1.0


def test_a_non_monotone_decoder_is_caught_along_grid_lines() -> None:
    # the gap folds back in the middle of the square in task 1: |z2| instead of z2
    folded = decoder(lambda k, z: linear_style(z if k == 0 else np.stack([z[:, 0], 2 * np.abs(z[:, 1]) - 1], 1)))
    m = decoded_metrics(folded, read_style, 2, LOW, HIGH, TOL, style_dim=2)
    assert m.line_monotone[0] == 1.0
    assert m.line_monotone[1] == pytest.approx(0.5)  # the 9 lines along z2 fold, the 9 along z1 do not
    assert m.monotonicity[1] < 0.9


def test_nan_and_unmeasurable_points_are_misses_with_a_warning() -> None:
    def style(k: int, z: np.ndarray) -> np.ndarray:
        out = linear_style(z)
        if k == 1:
            out[0] = np.nan  # the first grid point decodes to NaN in task 1
        return out

    def measure_one(traj: np.ndarray, task: int) -> np.ndarray:
        if task == 0 and traj[0, 0] > 99.0:
            raise ValueError("too fast to measure")
        return traj[0]

    with pytest.warns(UserWarning, match="could not be measured"):
        m = decoded_metrics(decoder(style), per_point_measure(measure_one, 2), 2, LOW, HIGH, TOL, style_dim=2)
    assert m.n_missing == 1 + 9  # the NaN point, and the 9 points at 100 km/h in task 0
    assert m.agreement == pytest.approx(71 / 81)
    assert m.out_of_range == pytest.approx(10 / 162)


def test_reference_rows_put_floors_and_a_ceiling_beside_a_model() -> None:
    grid = latent_grid(2, 9)
    ceiling = decoded_metrics_from_styles(grid, reference_styles("ceiling", grid, LOW, HIGH, 2), LOW, HIGH, TOL)
    assert ceiling.agreement == 1.0 and ceiling.coverage == (1.0, 1.0)
    corner = decoded_metrics_from_styles(grid, reference_styles("corner", grid, LOW, HIGH, 2), LOW, HIGH, TOL)
    assert corner.agreement == 1.0 and corner.coverage == (4 / 16, 4 / 16)  # only the corner cells
    demos = np.array([[40.0, 10.0], [40.0, 30.0], [100.0, 10.0], [100.0, 30.0], [70.0, 20.0]])
    rnd = reference_styles("random", grid, LOW, HIGH, 2, demos, np.random.default_rng(0))
    random_metrics = decoded_metrics_from_styles(grid, rnd, LOW, HIGH, TOL)
    assert random_metrics.agreement < 0.4 and max(random_metrics.monotonicity) < 0.2
    with pytest.raises(ValueError, match="rng"):
        reference_styles("random", grid, LOW, HIGH, 2)


def test_bad_shapes_and_ranges_are_refused() -> None:
    grid = latent_grid(2, 3)
    good = np.zeros((9, 2, 2)) + 50.0
    with pytest.raises(ValueError, match="styles must be"):
        decoded_metrics_from_styles(grid, good[:5], LOW, HIGH, TOL)
    with pytest.raises(ValueError, match="tolerance must have one entry"):
        decoded_metrics_from_styles(grid, good, LOW, HIGH, [1.0])
    with pytest.raises(ValueError, match="style_high must exceed"):
        decoded_metrics_from_styles(grid, good, HIGH, LOW, TOL)
    with pytest.raises(ValueError, match="points_per_dim"):
        latent_grid(2, 1)
    with pytest.raises(ValueError, match="decode must return"):
        decoded_metrics(lambda z: np.zeros((len(z), 3, 2, 2)), read_style, 2, LOW, HIGH, TOL, style_dim=2)
