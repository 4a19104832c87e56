"""The participant models on their own (no engine): they aim, learn, choose and answer as documented."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from study.simulated.axes import StyleAxes
from study.simulated.clicker import PecanClicker
from study.simulated.params import PRESETS, ParticipantParams, preset
from study.simulated.responder import AprelResponder, choice_probability
from study.simulated.slider import SliderUser

DRIVING = StyleAxes.from_ranges([(40.0, 100.0), (10.0, 30.0)])
TASKS = ("highway", "intersection")


def _space(z: np.ndarray) -> dict[str, tuple[float, float]]:
    """A strongly non-linear but monotone canonical space, slightly different per task (km/h, ft):
    bilinear interpolation of its corners is far off in the middle."""
    z = np.asarray(z, dtype=float)
    speed = 70 + 30 * np.sign(z[0]) * np.abs(z[0]) ** 0.4
    return {t: (speed + off, 20 + 10 * z[1] ** 3 - off / 3) for t, off in zip(TASKS, (0.0, 2.0))}


def _corners():
    return {c: {t: (None, s) for t, s in _space(np.array(c)).items()} for c in ((-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0))}


TIGHT = (6.0, 2.0)  # tighter than the study's ±15 km/h, ±5 ft, so that aiming matters


def _clicks_to_reach(clicker: PecanClicker, target_id: int, target, limit: int = 10) -> int:
    tol = TIGHT
    for n in range(1, limit + 1):
        z = clicker.choose(target_id, target, tol)
        styles = _space(np.array(z))
        clicker.observe(z, [SimpleNamespace(task=t, style=s) for t, s in styles.items()])
        if all(abs(s[0] - target[0]) <= tol[0] and abs(s[1] - target[1]) <= tol[1] for s in styles.values()):
            return n
    return limit + 1


def test_clicker_corrects_toward_the_target_and_learns_across_targets() -> None:
    targets = [(60.0, 24.0), (85.0, 14.0), (75.0, 27.0), (55.0, 13.0), (90.0, 22.0), (68.0, 17.0)]
    counts = {}
    for memory in (True, False):
        total = []
        for seed in range(8):
            c = PecanClicker(ParticipantParams(memory=memory), np.random.default_rng(seed), DRIVING, TASKS)
            c.see_corners(_corners())
            total.append([_clicks_to_reach(c, i, t) for i, t in enumerate(targets)])
        counts[memory] = np.array(total)
    assert (counts[True] <= 10).mean() > 0.9, "the clicker should usually reach a reachable target"
    # with memory the later targets need no more clicks than without (earlier clicks stay observations)
    assert counts[True][:, 3:].mean() < counts[False][:, 3:].mean()


def test_clicker_is_deterministic_and_stays_in_the_square() -> None:
    runs = []
    for _ in range(2):
        c = PecanClicker(preset("sloppy"), np.random.default_rng(3), DRIVING, TASKS)
        c.see_corners(_corners())
        runs.append([c.choose(0, (99.0, 29.5), (15.0, 5.0)) for _ in range(4)])
    assert runs[0] == runs[1]
    assert all(abs(v) <= 1.0 for z in runs[0] for v in z)
    assert len(set(runs[0])) == 4, "a failed click is not repeated"


def test_clicker_needs_the_four_corners() -> None:
    c = PecanClicker(ParticipantParams(), np.random.default_rng(0), DRIVING, TASKS)
    with pytest.raises(RuntimeError, match="see_corners"):
        c.choose(0, (60.0, 20.0), (15.0, 5.0))
    partial = dict(list(_corners().items())[:3])
    with pytest.raises(ValueError, match=r"lack \[\(1.0, 1.0\)\]"):
        c.see_corners(partial)


def test_slider_user_previews_then_executes_near_the_target() -> None:
    axes = lambda task: StyleAxes.from_ranges([(20.0, 40.0)])  # noqa: E731
    distance = {"handover_plate": lambda v: 30 + 9 * v, "pour_coffee": lambda v: 30.5 + 9 * v}
    user = SliderUser(ParticipantParams(max_previews=6), np.random.default_rng(1), axes)
    previews = 0
    for _ in range(10):
        preview, v = user.act(1, "handover_plate", 35.0, 1.5, True, previews)
        user.observe(1, "handover_plate", v, distance["handover_plate"](v), preview)
        if not preview:
            break
        previews += 1
    assert not preview and previews <= 6
    assert abs(distance["handover_plate"](v) - 35.0) <= 1.5
    # no preview allowed: executes at once, using what it learned in the other task
    preview, v = user.act(2, "pour_coffee", 25.0, 1.5, False, 0)
    assert not preview and abs(distance["pour_coffee"](v) - 25.0) <= 3.0


def test_responder_prefers_the_closer_style_with_its_rationality() -> None:
    target = (70.0, 20.0)
    near, far = (72.0, 21.0), (95.0, 12.0)
    assert choice_probability(near, far, target, DRIVING, 10.0) > 0.9
    assert choice_probability(far, near, target, DRIVING, 10.0) < 0.1
    assert choice_probability(near, near, target, DRIVING, 10.0) == pytest.approx(0.5)
    assert choice_probability(near, far, target, DRIVING, 1.0) < choice_probability(near, far, target, DRIVING, 10.0)
    # units are normalised: 6 km/h off counts like 2 ft off
    assert choice_probability((76.0, 20.0), (70.0, 22.0), target, DRIVING, 10.0) == pytest.approx(0.5)
    r = AprelResponder(3.0, np.random.default_rng(0), DRIVING)
    answers = [r.answer(near, far, target) for _ in range(400)]
    expected = choice_probability(near, far, target, DRIVING, 3.0)
    assert abs(answers.count(0) / 400 - expected) < 0.07


def test_parameters_are_checked_by_name() -> None:
    with pytest.raises(ValueError, match="perception_noise must be a finite number >= 0"):
        ParticipantParams(perception_noise=-0.1)
    with pytest.raises(ValueError, match="rationality must be a finite number > 0"):
        ParticipantParams(rationality=float("nan"))
    with pytest.raises(ValueError, match="max_previews must be an integer >= 0"):
        ParticipantParams(max_previews=1.5)
    with pytest.raises(ValueError, match="unknown participant parameter"):
        ParticipantParams().replace(speed=3)
    with pytest.raises(ValueError, match="unknown participant model 'x'; valid models: typical, careful"):
        preset("x")
    assert set(PRESETS) >= {"typical", "careful", "sloppy", "forgetful"}


def test_reachability_ceiling_on_the_engine_fake() -> None:
    """The fake space is linear (intersection 3 km/h faster): every target is reachable; with a
    tolerance tighter than that offset none is."""
    import dataclasses

    from study_fakes import fake_driving_resources
    from study.protocols import load_protocol
    from study.simulated.reachability import reachable_fraction

    res, proto = fake_driving_resources(with_pools=False), load_protocol("followup")
    assert reachable_fraction(res, proto, grid=21, n_targets=50) == 1.0
    tight = dataclasses.replace(proto, tolerance=(1.0, 5.0))
    assert reachable_fraction(res, tight, grid=21, n_targets=50) == 0.0
