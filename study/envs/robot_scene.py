"""The pybullet scene: a UFactory xArm6 on a table, a seated user, and the task objects.

One DIRECT client per process, built on first use and cached (`get_scene()`); callers hold
`SCENE_LOCK` while they use it, because pybullet clients are not thread-safe and the study app
serves sessions from several threads. Kinematics (FK, IK, collision queries) set joint states with
`resetJointState`; nothing is reloaded between calls.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass

import numpy as np

from study.envs import robot_geometry as geo

ARM_URDF = "xarm/xarm6_robot.urdf"  # shipped in pybullet_data
ARM_JOINTS = (1, 2, 3, 4, 5, 6)  # pybullet joint indices of joint1..joint6 (0 is the fixed base)
EE_LINK = 6  # link6, the flange: its frame origin is "the end effector"
N_JOINTS = len(ARM_JOINTS)
# From xarm6_robot.urdf (rad); tests check them against the loaded model.
JOINT_LOWER = np.array([-2 * np.pi, -2.059, -3.927, -2 * np.pi, -1.69297, -2 * np.pi])
JOINT_UPPER = np.array([2 * np.pi, 2.0944, 0.19198, 2 * np.pi, np.pi, 2 * np.pi])
JOINT_EFFORT = np.array([50.0, 50.0, 32.0, 32.0, 32.0, 20.0])  # N·m
JOINT_MAX_VELOCITY = 3.14  # rad/s, every joint
# IK seed for the start poses: elbow up, flange pointing down in front of the arm.
HOME_Q = np.array([0.0, -0.3, -1.0, 0.0, 1.3, 0.0])
# Links checked against the table (the base and link1 stand on it) and against the user (all).
TABLE_CHECK_LINKS = (2, 3, 4, 5, 6)
USER_CHECK_LINKS = (-1, 1, 2, 3, 4, 5, 6)
# pybullet link index -> URDF link name (-1, the URDF's "world" root, has no collision shape;
# link 0 is link_base, fixed to it). Every link 0..6 has a convex-decomposed (VHACD) mesh.
LINK_NAMES = {-1: "world", 0: "link_base", 1: "link1", 2: "link2", 3: "link3", 4: "link4",
              5: "link5", 6: "link6"}
# Arm self-collision: every pair of links that are not adjacent in the (serial) chain. Adjacent
# pairs (a joint's parent and child) are skipped: their collision meshes overlap by 0.3-0.9 cm at
# every pose (measured at HOME_Q and the task start poses). The 15 other pairs keep >= 3.8 cm at
# HOME_Q and every start pose (the closest: link4-link6 3.9 cm, link_base-link2 6.6 cm), so no
# other pair is excluded.
SELF_CHECK_PAIRS = tuple((a, b) for a in range(7) for b in range(a + 2, 7))
# Collision proxies of the carried objects: the drawn shapes (OBJECT_PARTS), as collision-only
# bodies that collide with nothing in the simulation (filter mask 0) and are parked far out of the
# camera's view except while a query runs (TinyRenderer would draw a collision-only body).
PROXY_PARK = (0.0, 0.0, -50.0)



@dataclass(frozen=True)
class ObjectPart:
    """One primitive of a carried object, in the flange frame: a cylinder (radius, length m) or a
    box (half extents m), centred `offset` m from the flange."""

    kind: str
    offset: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    radius: float = 0.0
    length: float = 0.0
    half_extents: tuple[float, float, float] = (0.0, 0.0, 0.0)


_KETTLE_RGBA = (0.2, 0.2, 0.22, 1.0)
# The carried objects, drawn (Scene._object) and collision-checked (Scene._proxy) from one table.
OBJECT_PARTS: dict[str, tuple[ObjectPart, ...]] = {
    "plate": (ObjectPart("cylinder", (0, 0, 0.05), (0.95, 0.95, 0.92, 1), radius=0.08, length=0.012),),
    "cup": (ObjectPart("cylinder", (0, 0, 0.07), (0.95, 0.65, 0.15, 1), radius=0.035, length=0.09),),
    "kettle": (
        ObjectPart("cylinder", (0, 0, 0.1), _KETTLE_RGBA, radius=0.06, length=0.14),
        ObjectPart("box", (0.09, 0, 0.08), _KETTLE_RGBA, half_extents=(0.06, 0.012, 0.012)),  # spout
    ),
}

SCENE_LOCK = threading.RLock()


@dataclass(frozen=True)
class Contact:
    """An arm link closer than the margin to an obstacle; distance in m (negative: penetration)."""

    link: int
    obstacle: str
    distance: float


@dataclass(frozen=True)
class SelfContact:
    """Two non-adjacent arm links closer than the margin; distance in m (negative: penetration)."""

    link_a: int
    link_b: int
    distance: float

    @property
    def names(self) -> str:
        return f"{LINK_NAMES[self.link_a]}-{LINK_NAMES[self.link_b]}"


@dataclass(frozen=True)
class ObjectContact:
    """The carried object's proxy closer than the margin to an obstacle; distance in m."""

    obj: str
    obstacle: str
    distance: float


class Scene:
    """The loaded world and kinematic helpers on one pybullet DIRECT client."""

    def __init__(self) -> None:
        import pybullet as p
        import pybullet_data

        self.p = p
        self.client = p.connect(p.DIRECT)
        cid = self.client
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        self.arm = p.loadURDF(ARM_URDF, useFixedBase=True, physicsClientId=cid)
        self.table = self._box(
            half=(
                (geo.TABLE_X_RANGE[1] - geo.TABLE_X_RANGE[0]) / 2,
                (geo.TABLE_Y_RANGE[1] - geo.TABLE_Y_RANGE[0]) / 2,
                geo.TABLE_THICKNESS / 2,
            ),
            pos=(
                sum(geo.TABLE_X_RANGE) / 2,
                sum(geo.TABLE_Y_RANGE) / 2,
                -geo.TABLE_THICKNESS / 2,
            ),
            rgba=(0.72, 0.56, 0.38, 1.0),
        )
        self.user = self._user()
        self.objects = {name: self._object(name) for name in ("plate", "cup", "kettle")}
        self.hide_objects()
        self.proxies = {name: self._proxy(name) for name in self.objects}

    # --- building ------------------------------------------------------------------------------
    def _box(self, half, pos, rgba, collide: bool = True) -> int:
        p, cid = self.p, self.client
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=cid)
        col = (
            p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
            if collide
            else -1
        )
        return p.createMultiBody(0, col, vis, basePosition=pos, physicsClientId=cid)

    def _user(self) -> int:
        """Torso capsule with a head sphere on top, standing on the user's axis."""
        p, cid = self.p, self.client
        z_lo, z_hi = geo.USER_Z_RANGE
        r, head = geo.USER_BODY_RADIUS, geo.USER_HEAD_RADIUS
        torso_len = (z_hi - 2 * head) - z_lo - 2 * r
        torso_z = z_lo + r + torso_len / 2
        skin = (0.35, 0.55, 0.85, 1.0)
        shapes = dict(
            shapeTypes=[p.GEOM_CAPSULE, p.GEOM_SPHERE],
            radii=[r, head],
            lengths=[torso_len, 0.0],
            collisionFramePositions=[[0, 0, 0], [0, 0, z_hi - head - torso_z]],
        )
        col = p.createCollisionShapeArray(**shapes, physicsClientId=cid)
        vis = p.createVisualShapeArray(
            shapeTypes=shapes["shapeTypes"],
            radii=shapes["radii"],
            lengths=shapes["lengths"],
            visualFramePositions=shapes["collisionFramePositions"],
            rgbaColors=[skin, (0.95, 0.80, 0.65, 1.0)],
            physicsClientId=cid,
        )
        return p.createMultiBody(
            0, col, vis, basePosition=(*geo.USER_XY, torso_z), physicsClientId=cid
        )

    def _object_shape_args(self, name: str) -> dict:
        """OBJECT_PARTS[name] as the keyword arguments pybullet's shape-array builders share."""
        p, parts = self.p, OBJECT_PARTS[name]
        kinds = {"cylinder": p.GEOM_CYLINDER, "box": p.GEOM_BOX}
        return {
            "shapeTypes": [kinds[part.kind] for part in parts],
            "radii": [part.radius for part in parts],
            "lengths": [part.length for part in parts],
            "halfExtents": [list(part.half_extents) for part in parts],
        }

    def _object(self, name: str) -> int:
        """A visual-only object drawn below the flange (no collision shape: it is carried)."""
        p, cid = self.p, self.client
        vis = p.createVisualShapeArray(
            **self._object_shape_args(name),
            visualFramePositions=[list(part.offset) for part in OBJECT_PARTS[name]],
            rgbaColors=[part.rgba for part in OBJECT_PARTS[name]],
            physicsClientId=cid,
        )
        return p.createMultiBody(0, -1, vis, basePosition=(0, 0, -5), physicsClientId=cid)

    def _proxy(self, name: str) -> int:
        """Collision-only twin of `_object(name)` (the same OBJECT_PARTS), parked out of view."""
        p, cid = self.p, self.client
        col = p.createCollisionShapeArray(
            **self._object_shape_args(name),
            collisionFramePositions=[list(part.offset) for part in OBJECT_PARTS[name]],
            physicsClientId=cid,
        )
        body = p.createMultiBody(0, col, -1, basePosition=PROXY_PARK, physicsClientId=cid)
        p.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=cid)
        return body

    def hide_objects(self) -> None:
        """Move every carried object out of view."""
        for body in self.objects.values():
            self.p.resetBasePositionAndOrientation(body, (0, 0, -5), (0, 0, 0, 1),
                                                   physicsClientId=self.client)

    # --- kinematics ----------------------------------------------------------------------------
    def set_q(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Set the six joint positions (rad) and velocities (rad/s, default 0) directly."""
        for i, j in enumerate(ARM_JOINTS):
            v = 0.0 if qd is None else float(qd[i])
            self.p.resetJointState(self.arm, j, float(q[i]), v, physicsClientId=self.client)

    def get_q(self) -> np.ndarray:
        """Current joint positions (rad)."""
        states = self.p.getJointStates(self.arm, ARM_JOINTS, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Flange position (m) and orientation quaternion (x, y, z, w) at the current state."""
        st = self.p.getLinkState(self.arm, EE_LINK, computeForwardKinematics=True,
                                 physicsClientId=self.client)
        return np.array(st[4]), np.array(st[5])

    def fk(self, joint_path: np.ndarray) -> np.ndarray:
        """Flange positions (n, 3) in m for joint rows (n, 6) in rad."""
        out = np.empty((len(joint_path), 3))
        for k, q in enumerate(joint_path):
            self.set_q(q)
            out[k] = self.ee_pose()[0]
        return out

    def ik(self, pos, quat, seed_q: np.ndarray, iterations: int = 200) -> np.ndarray:
        """Joint positions reaching `pos`/`quat`, searched from `seed_q` (bounded iterations)."""
        self.set_q(seed_q)
        sol = self.p.calculateInverseKinematics(
            self.arm, EE_LINK, list(pos), list(quat),
            maxNumIterations=iterations, residualThreshold=1e-6, physicsClientId=self.client,
        )
        return np.asarray(sol[:N_JOINTS], dtype=float)

    def contacts(self, q: np.ndarray, margin: float = 0.0) -> list[Contact]:
        """Arm links within `margin` m of the table or the user at joint positions `q`."""
        self.set_q(q)
        found: list[Contact] = []
        for body, name, links in ((self.table, "table", TABLE_CHECK_LINKS),
                                  (self.user, "user", USER_CHECK_LINKS)):
            for link in links:
                pts = self.p.getClosestPoints(self.arm, body, margin, linkIndexA=link,
                                              physicsClientId=self.client)
                if pts:
                    found.append(Contact(link, name, min(pt[8] for pt in pts)))
        return found

    def self_contacts(self, q: np.ndarray | None = None, margin: float = 0.0) -> list[SelfContact]:
        """Non-adjacent arm link pairs (SELF_CHECK_PAIRS) within `margin` m of each other at joint
        positions `q` (None: the current state, e.g. during a simulation)."""
        if q is not None:
            self.set_q(q)
        found: list[SelfContact] = []
        for a, b in SELF_CHECK_PAIRS:
            pts = self.p.getClosestPoints(self.arm, self.arm, margin, linkIndexA=a, linkIndexB=b,
                                          physicsClientId=self.client)
            if pts:
                found.append(SelfContact(a, b, min(pt[8] for pt in pts)))
        return found

    def object_contacts(self, obj: str, q: np.ndarray | None = None,
                        margin: float = 0.0) -> list[ObjectContact]:
        """The carried `obj`'s proxy within `margin` m of the table or the user, drawn where the
        object is drawn (at the flange pose) for joint positions `q` (None: the current state)."""
        if q is not None:
            self.set_q(q)
        pos, quat = self.ee_pose()
        p, cid, proxy = self.p, self.client, self.proxies[obj]
        found: list[ObjectContact] = []
        p.resetBasePositionAndOrientation(proxy, list(pos), list(quat), physicsClientId=cid)
        try:
            for body, name in ((self.table, "table"), (self.user, "user")):
                pts = p.getClosestPoints(proxy, body, margin, physicsClientId=cid)
                if pts:
                    found.append(ObjectContact(obj, name, min(pt[8] for pt in pts)))
        finally:
            p.resetBasePositionAndOrientation(proxy, PROXY_PARK, (0, 0, 0, 1), physicsClientId=cid)
        return found


_SCENE: tuple[int, Scene] | None = None


def get_scene() -> Scene:
    """The process's scene (built on first use; rebuilt in a forked child). Hold SCENE_LOCK."""
    global _SCENE
    with SCENE_LOCK:
        if _SCENE is None or _SCENE[0] != os.getpid():
            _SCENE = (os.getpid(), Scene())
        return _SCENE[1]


def quat_from_rpy(rpy) -> np.ndarray:
    """Quaternion (x, y, z, w) of roll-pitch-yaw angles (rad)."""
    return np.asarray(get_scene().p.getQuaternionFromEuler(list(rpy)))
