"""Arm self-collision and carried-object checks (demonstrator, path_collisions, backend)."""

from __future__ import annotations

import numpy as np
import pytest

from study.envs import robot as R
from study.envs import robot_geometry as geo
from study.envs.robot_backend import SimulatedRobotBackend
from study.envs.robot_scene import (
    HOME_Q,
    JOINT_UPPER,
    PROXY_PARK,
    SCENE_LOCK,
    SELF_CHECK_PAIRS,
    get_scene,
    quat_from_rpy,
)


def _folded() -> np.ndarray:
    """HOME_Q with the elbow folded to joint3's limit: the wrist ends up in the base and link1."""
    q = HOME_Q.copy()
    q[2] = JOINT_UPPER[2]
    return q


def _cup_into_the_table() -> np.ndarray:
    """place_cup's demo at 30 cm plus a last waypoint 4 cm below the goal (cup 3.5 cm deep)."""
    spec = geo.TASK_SPECS["place_cup"]
    demo = R.generate_demo("place_cup", 30.0)
    with SCENE_LOCK:
        low = R._solve_waypoint("place_cup", 20, np.array([0.37, -0.44, 0.08]),
                                quat_from_rpy(spec.tool_rpy), demo[-1])
    return np.vstack([demo, low])


def test_every_arm_link_has_a_collision_mesh() -> None:
    with SCENE_LOCK:
        scene = get_scene()
        p = scene.p
        for link in range(7):
            shapes = p.getCollisionShapeData(scene.arm, link, physicsClientId=scene.client)
            assert shapes and all(s[2] == p.GEOM_MESH for s in shapes), link


def test_self_check_skips_exactly_the_adjacent_links_and_no_checked_pair_is_close_at_rest() -> None:
    with SCENE_LOCK:
        scene = get_scene()
        p, cid = scene.p, scene.client
        parents = {j: p.getJointInfo(scene.arm, j, physicsClientId=cid)[16] for j in range(1, 7)}
        adjacent = {(parents[j], j) for j in parents}
        every = {(a, b) for a in range(7) for b in range(a + 1, 7)}
        assert set(SELF_CHECK_PAIRS) == every - adjacent
        for q in (HOME_Q, *(R.start_pose(t) for t in R.TASKS)):
            scene.set_q(q)
            for a, b in adjacent:  # why they are skipped: the meshes overlap at the joints
                pts = p.getClosestPoints(scene.arm, scene.arm, 0.0, linkIndexA=a, linkIndexB=b,
                                         physicsClientId=cid)
                assert pts and min(pt[8] for pt in pts) < 0
            assert scene.self_contacts(q, R.SELF_CLEARANCE_M) == []


def test_folded_elbow_is_reported_as_self_collision() -> None:
    with SCENE_LOCK:
        scene = get_scene()
        hits = {c.names: c.distance for c in scene.self_contacts(_folded())}
        assert scene.contacts(_folded(), 0.0) == []  # only the self check sees it
    assert {"link_base-link6", "link1-link5"} <= set(hits)
    assert max(hits.values()) < 0
    path = np.linspace(HOME_Q, _folded(), 8)
    with pytest.raises(ValueError, match=r"link_base-link6 .*self-collision.* at waypoint 6\.5"):
        with SCENE_LOCK:
            R._check_feasible("place_cup", path)
    assert any("self-collision" in m for m in R.path_collisions(path, "place_cup"))


@pytest.mark.parametrize("task", R.TASKS)
def test_normal_demos_pass_every_check(task: str) -> None:
    for style in (30.0, 40.0):
        assert R.path_collisions(R.generate_demo(task, style), task) == []


def test_carried_object_in_the_table_is_reported() -> None:
    path = _cup_into_the_table()
    with SCENE_LOCK:
        scene = get_scene()
        hits = scene.object_contacts("cup", path[-1])
        assert scene.contacts(path[-1], 0.0) == []  # the arm itself is clear of the table
        assert [h.obstacle for h in hits] == ["table"] and hits[0].distance < -0.03
        assert scene.p.getBasePositionAndOrientation(scene.proxies["cup"])[0] == PROXY_PARK
        with pytest.raises(ValueError, match=r"carried cup comes within -1\.5 cm of the table.*"
                                             r"waypoint 19\.5"):
            R._check_feasible("place_cup", path)


def test_proxies_are_the_drawn_shapes() -> None:
    with SCENE_LOCK:
        scene = get_scene()
        p, cid = scene.p, scene.client
        for name, body in scene.objects.items():
            drawn = [(v[2], v[3], v[5]) for v in p.getVisualShapeData(body, physicsClientId=cid)]
            proxy = [(c[2], c[3], c[5]) for c in
                     p.getCollisionShapeData(scene.proxies[name], -1, physicsClientId=cid)]
            assert [t for t, _, _ in proxy] == [t for t, _, _ in drawn], name
            for (_, dims, pos), (_, dims_drawn, pos_drawn) in zip(proxy, drawn):
                np.testing.assert_allclose(dims, dims_drawn, atol=1e-6, err_msg=name)
                np.testing.assert_allclose(pos, pos_drawn, atol=1e-6, err_msg=name)


def test_known_object_user_contacts_are_reported_not_enforced(monkeypatch) -> None:
    """docs/robot.md: at the closest styles the kettle's spout and the plate's rim reach the
    user's torso; the demonstrator does not refuse them (ENFORCE_OBJECT_USER_CLEARANCE)."""
    q = R.generate_demo("pour_coffee", 20.0)
    problems = R.path_collisions(q, "pour_coffee")
    assert problems and all("carried kettle" in m and "of the user" in m for m in problems)
    assert not R.ENFORCE_OBJECT_USER_CLEARANCE
    monkeypatch.setattr(R, "ENFORCE_OBJECT_USER_CLEARANCE", True)
    with pytest.raises(ValueError, match=r"carried kettle .* of the user .* at waypoint 8\.5"):
        with SCENE_LOCK:
            R._check_feasible("pour_coffee", q)


def test_backend_reports_self_collision_and_the_object_in_the_table() -> None:
    backend = SimulatedRobotBackend(duration_s=2.0)
    folded = backend.execute(np.linspace(HOME_Q, _folded(), 8), "place_cup")
    assert folded.contacts == ("self",)
    assert any(d.startswith("link_base-link6 (self-collision) at waypoint 6.")
               for d in folded.contact_details)
    cup = backend.execute(_cup_into_the_table(), "place_cup")
    assert cup.contacts == ("cup-table",)
    assert cup.contact_details == ("the carried cup touched the table at waypoint 19.4",)
