"""Robot platforms (robosuite): scripted demos, their verification, the FK style measure."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")
pytest.importorskip("mujoco")

from study.envs import platforms as P  # noqa: E402


@pytest.fixture(scope="module")
def panda_demo() -> P.PlatformDemo:
    return P.generate_demo("panda", (30.0, 0.02, 1.05), seed=3)


def test_a_panda_demo_puts_the_box_in_the_target_compartment_with_the_commanded_style(panda_demo) -> None:
    P.verify(panda_demo)  # raises DemoFailure otherwise
    d = panda_demo
    assert d.states.shape == (P.N_STEPS, P.STATE_WIDTH)
    assert np.all(d.states[:, P.ARM_DOF["panda"] + P.GRIPPER_DOF["panda"]:] == 0.0)  # zero padding
    err = np.abs(d.measured - np.array([30.0, 0.02, 1.05]))
    assert np.all(err <= np.asarray(P.STYLE_TOL)), err
    assert abs(d.box_yaw_at_release - 30.0) <= P.YAW_TOL_DEG  # the box itself turned, not only the hand
    assert np.all(np.asarray(P.COMPARTMENT_LOW) < d.box_final) and np.all(d.box_final < P.COMPARTMENT_HIGH)


def test_the_same_arguments_give_identical_states(panda_demo) -> None:
    again = P.generate_demo("panda", (30.0, 0.02, 1.05), seed=3)
    np.testing.assert_array_equal(again.states, panda_demo.states)


def test_the_style_is_measured_from_the_states_alone(panda_demo) -> None:
    np.testing.assert_allclose(P.measure_style(panda_demo.states, "panda"), panda_demo.measured)
    never_closed = panda_demo.states.copy()
    never_closed[:, P.ARM_DOF["panda"]] = P.GRIP_OPEN["panda"]
    assert np.all(np.isnan(P.measure_style(never_closed, "panda")))
    never_opened = panda_demo.states.copy()
    never_opened[:, P.ARM_DOF["panda"]] = P.GRIP_HOLD["panda"]
    assert np.all(np.isnan(P.measure_style(never_opened, "panda")))
    with pytest.raises(ValueError, match="shape"):
        P.measure_style(panda_demo.states[:, :9], "panda")


def test_forward_kinematics_moves_with_the_joints(panda_demo) -> None:
    q = panda_demo.states[:, :7]
    pos, rot = P.ee_poses("panda", q)
    assert pos.shape == (len(q), 3) and rot.shape == (len(q), 3, 3)
    np.testing.assert_allclose(rot[0] @ rot[0].T, np.eye(3), atol=1e-9)
    assert np.linalg.norm(pos[-1] - pos[0]) > 0.3  # from above bin1 to above bin2


def test_a_missed_style_or_a_dropped_box_fails_verification(panda_demo) -> None:
    import dataclasses

    off = dataclasses.replace(panda_demo, commanded=panda_demo.commanded + np.array([0.0, 0.03, 0.0]))
    with pytest.raises(P.DemoFailure, match="misses the commanded"):
        P.verify(off)
    dropped = dataclasses.replace(panda_demo, box_final=np.array([0.1, -0.25, 0.85]))  # still in bin1
    with pytest.raises(P.DemoFailure, match="outside bin2"):
        P.verify(dropped)
    turned = dataclasses.replace(panda_demo, box_yaw_at_release=panda_demo.commanded[0] - 20.0)
    with pytest.raises(P.DemoFailure, match="yaw at release"):
        P.verify(turned)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown robot 'baxter'"):
        P.generate_demo("baxter", (0.0, 0.0, 1.05))
    with pytest.raises(ValueError, match="box yaw 60 deg is outside"):
        P.generate_demo("panda", (60.0, 0.0, 1.05))
    with pytest.raises(ValueError, match="3 finite numbers"):
        P.generate_demo("panda", (0.0, 0.0))


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["kuka", "ur5"])
def test_kuka_and_ur5_demos_at_two_corners_are_verified(robot) -> None:
    for style in ((-45.0, -0.035, 1.0), (45.0, 0.035, 1.1)):
        demo = P.generate_demo(robot, style, seed=0)
        P.verify(demo)
        assert np.all(np.abs(demo.measured - style) <= np.asarray(P.STYLE_TOL))
