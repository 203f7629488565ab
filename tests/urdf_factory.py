"""URDF generators for tests: random spatial chains and a branched dual-arm robot.

Everything is seeded; the generated robots exercise tilted joint axes, offset
joints, full (non-diagonal) inertia tensors, continuous, prismatic and fixed
joints, and a massless frame link on a fixed joint.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def _vec(v: np.ndarray) -> str:
    return " ".join(f"{x:.17g}" for x in v)


def random_inertia(rng: np.random.Generator, scale: float) -> np.ndarray:
    """A physically valid full inertia tensor: rotated principal moments from a random box."""
    sides = rng.uniform(0.2, 1.0, 3)
    mass = 1.0
    moments = mass / 12.0 * np.array([sides[1] ** 2 + sides[2] ** 2,
                                      sides[0] ** 2 + sides[2] ** 2,
                                      sides[0] ** 2 + sides[1] ** 2])
    R = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    return scale * R @ np.diag(moments) @ R.T


def inertial_xml(mass: float, com: np.ndarray, inertia: np.ndarray) -> str:
    return (f'<inertial><origin xyz="{_vec(com)}" rpy="0 0 0"/><mass value="{mass:.17g}"/>'
            f'<inertia ixx="{inertia[0,0]:.17g}" ixy="{inertia[0,1]:.17g}" ixz="{inertia[0,2]:.17g}" '
            f'iyy="{inertia[1,1]:.17g}" iyz="{inertia[1,2]:.17g}" izz="{inertia[2,2]:.17g}"/></inertial>')


def _joint(name: str, kind: str, parent: str, child: str, xyz: np.ndarray, rpy: np.ndarray,
           axis: np.ndarray | None) -> str:
    axis_xml = f'<axis xyz="{_vec(axis)}"/>' if axis is not None else ""
    limit = '<limit lower="-1" upper="1" effort="100" velocity="10"/>' if kind in ("revolute", "prismatic") else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>{axis_xml}{limit}</joint>')


def random_chain_urdf(n_joints: int = 12, seed: int = 0) -> str:
    """A spatial serial chain of revolute joints with tilted axes on a 200 kg base."""
    rng = np.random.default_rng(seed)
    parts = ['<?xml version="1.0"?><robot name="random_chain">',
             f'<link name="base">{inertial_xml(200.0, np.zeros(3), random_inertia(rng, 300.0))}</link>']
    parent = "base"
    for i in range(n_joints):
        child = f"link{i + 1}"
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        xyz = rng.uniform(-0.3, 0.3, 3) + (np.array([0.5, 0, 0]) if i == 0 else np.zeros(3))
        parts.append(_joint(f"joint{i + 1}", "revolute", parent, child, xyz, rng.uniform(-1, 1, 3), axis))
        mass = rng.uniform(1.0, 8.0)
        parts.append(f'<link name="{child}">'
                     f'{inertial_xml(mass, rng.uniform(-0.2, 0.2, 3), random_inertia(rng, mass))}</link>')
        parent = child
    parts.append(_joint("tool_joint", "fixed", parent, "tool", np.array([0.1, 0, 0]), np.zeros(3), None))
    parts.append('<link name="tool"/></robot>')
    return "".join(parts)


def dual_arm_urdf(seed: int = 1) -> str:
    """Two arms on one base; revolute, continuous, prismatic and fixed joints.

    The left arm ends in a massive link rigidly attached by a fixed joint (merged
    by Pinocchio); a massless "camera" frame link hangs on a fixed joint.
    """
    rng = np.random.default_rng(seed)
    parts = ['<?xml version="1.0"?><robot name="dual_arm">',
             f'<link name="base">{inertial_xml(400.0, np.array([0.01, -0.02, 0]), random_inertia(rng, 500.0))}</link>',
             _joint("camera_joint", "fixed", "base", "camera", np.array([0, 0, 0.6]), np.zeros(3), None),
             '<link name="camera"/>']
    arms = {"left": ["revolute", "continuous", "prismatic"], "right": ["revolute", "revolute", "continuous"]}
    for side, kinds in arms.items():
        parent = "base"
        sign = 1.0 if side == "left" else -1.0
        for i, kind in enumerate(kinds):
            child = f"{side}_link{i + 1}"
            axis = rng.standard_normal(3)
            axis /= np.linalg.norm(axis)
            xyz = np.array([0.0, sign * 0.6, 0.1]) if i == 0 else rng.uniform(-0.4, 0.4, 3)
            parts.append(_joint(f"{side}_joint{i + 1}", kind, parent, child, xyz, rng.uniform(-1, 1, 3), axis))
            mass = rng.uniform(2.0, 10.0)
            parts.append(f'<link name="{child}">'
                         f'{inertial_xml(mass, rng.uniform(-0.2, 0.2, 3), random_inertia(rng, mass))}</link>')
            parent = child
        parts.append(_joint(f"{side}_wrist_fixed", "fixed", parent, f"{side}_hand", np.array([0.2, 0, 0]),
                            np.zeros(3), None))
        parts.append(f'<link name="{side}_hand">{inertial_xml(1.5, np.zeros(3), random_inertia(rng, 1.5))}</link>')
    parts.append("</robot>")
    return "".join(parts)


def planar_one_link_urdf(m0: float, I0: float, a0: float, m1: float, I1: float, a1: float) -> str:
    """Planar base plus one link about z: the closed form of dynamics.md applies."""
    ib = np.diag([I0, I0, I0])
    il = np.diag([I1 / 2 + 1e-3, I1 / 2 + 1e-3, I1])
    return ('<?xml version="1.0"?><robot name="one_link">'
            f'<link name="base">{inertial_xml(m0, np.zeros(3), ib)}</link>'
            + _joint("joint1", "revolute", "base", "link1", np.array([a0, 0, 0]), np.zeros(3), np.array([0, 0, 1.0]))
            + f'<link name="link1">{inertial_xml(m1, np.array([a1, 0, 0]), il)}</link></robot>')


#: An ASCII STL file of one triangle (a mesh Pinocchio's loaders read).
TRIANGLE_STL = ("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.2 0 0\nvertex 0 0.2 0\n"
                "endloop\nendfacet\nendsolid t\n")


def meshed_urdf(meshes: list[str]) -> str:
    """A base and a serial chain of ``len(meshes) - 1`` revolute links; link ``i`` shows the mesh ``meshes[i]``."""
    parts = ['<?xml version="1.0"?><robot name="meshed">']
    for i, mesh in enumerate(meshes):
        name = "base" if i == 0 else f"link{i}"
        inertial = inertial_xml(300.0, np.zeros(3), np.diag([30.0, 30.0, 30.0])) if i == 0 else \
            inertial_xml(5.0, np.array([0.25, 0, 0]), np.diag([0.05, 0.1, 0.1]))
        parts.append(f'<link name="{name}">{inertial}<visual><geometry><mesh filename="{mesh}"/></geometry></visual>'
                     '</link>')
        if i:
            parts.append(_joint(f"joint{i}", "revolute", "base" if i == 1 else f"link{i - 1}", name,
                                np.array([0.5, 0, 0]), np.zeros(3), np.array([0, 0, 1.0])))
    parts.append("</robot>")
    return "".join(parts)
