"""Spatial test systems: small URDF arms written here, the example-robot-data Panda, and
named builders of SpatialCaseSpec (two to four arms around a box)."""
from __future__ import annotations

import hashlib
import importlib.metadata

import numpy as np
import systems as S

from pipeline.mechanics.spatial.spec import SpatialCaseSpec, SpatialRobotSpec


def chain_urdf(name: str, joints: list[tuple[str, str, float, float]]) -> str:
    """URDF text of a serial chain: per joint (type, axis "x"/"y"/"z", link length along the
    link's local x (m), link mass (kg)); a fixed joint puts frame ``tool`` at the end of the
    last link. Link k's mass centre is mid-link, its inertia that of a thin rod plus a small
    isotropic part; joint k+1 sits at the end of link k, offset by 0.02 m in z."""
    axes = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}
    parts = [f'<robot name="{name}">', '<link name="base"/>']
    parent, origin = "base", "0 0 0.05"
    for k, (kind, axis, length, mass) in enumerate(joints):
        i_rod = mass * length ** 2 / 12.0
        parts.append(
            f'<link name="link{k + 1}"><inertial><origin xyz="{length / 2} 0 0" rpy="0 0 0"/>'
            f'<mass value="{mass}"/><inertia ixx="{1e-3 * mass}" iyy="{i_rod + 1e-3 * mass}" '
            f'izz="{i_rod + 1e-3 * mass}" ixy="0" ixz="0" iyz="0"/></inertial></link>')
        limit = '' if kind == "continuous" else '<limit lower="-3" upper="3" effort="40" velocity="2"/>'
        if kind == "continuous":
            limit = '<limit effort="30" velocity="2"/>'
        parts.append(
            f'<joint name="j{k + 1}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="link{k + 1}"/><origin xyz="{origin}" rpy="0 0 0"/>'
            f'<axis xyz="{axes[axis]}"/>{limit}</joint>')
        parent, origin = f"link{k + 1}", f"{length} 0 0.02"
    parts.append('<link name="tool"/>')
    parts.append(f'<joint name="tool_joint" type="fixed"><parent link="{parent}"/>'
                 f'<child link="tool"/><origin xyz="{origin}" rpy="0 0 0"/></joint>')
    parts.append("</robot>")
    return "\n".join(parts)


#: a 3-link arm: revolute about z, y, y (an elbow manipulator)
ARM3 = chain_urdf("arm3", [("revolute", "z", 0.3, 2.0), ("revolute", "y", 0.35, 1.5),
                           ("revolute", "y", 0.3, 1.0)])
#: a 4-link arm with a continuous joint: z, continuous y, y, x
ARM4 = chain_urdf("arm4", [("revolute", "z", 0.25, 2.0), ("continuous", "y", 0.3, 1.5),
                           ("revolute", "y", 0.3, 1.0), ("revolute", "x", 0.15, 0.5)])


def robot_urdf(rel: str) -> str:
    """The text of an example-robot-data URDF (``rel`` below its robots folder), found
    through the installed package."""
    dist = importlib.metadata.distribution("example-robot-data")
    return dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{rel}").read_text()


def panda_urdf() -> str:
    return robot_urdf("panda_description/urdf/panda.urdf")


def ur5_urdf() -> str:
    return robot_urdf("ur_description/urdf/ur5_robot.urdf")


def kinova_urdf() -> str:
    return robot_urdf("kinova_description/robots/kinova.urdf")


def robot(xml: str, *, tip: str, q_deg, torque_limit, point, normal, mu=0.5, cone="circular",
          pyramid_k=0, tip_offset=(0.0, 0.0, 0.0), base_rpy_deg=(0.0, 0.0, 0.0),
          name="test") -> SpatialRobotSpec:
    return SpatialRobotSpec(
        urdf=name, urdf_sha256=hashlib.sha256(xml.encode()).hexdigest(), urdf_xml=xml, tip=tip,
        q_deg=tuple(float(v) for v in q_deg), torque_limit=tuple(float(v) for v in torque_limit),
        point=tuple(float(v) for v in point), normal=tuple(float(v) for v in normal), mu=float(mu),
        cone=cone, pyramid_k=int(pyramid_k), tip_offset=tuple(tip_offset),
        base_rpy_deg=tuple(base_rpy_deg))


def arm3(point, normal, *, q_deg=(20.0, 30.0, 60.0), **kw) -> SpatialRobotSpec:
    return robot(ARM3, tip="tool", q_deg=q_deg, torque_limit=(40.0, 40.0, 25.0), point=point,
                 normal=normal, name="arm3.urdf", **kw)


def arm4(point, normal, *, q_deg=(-15.0, 40.0, 50.0, 30.0), **kw) -> SpatialRobotSpec:
    return robot(ARM4, tip="tool", q_deg=q_deg, torque_limit=(40.0, 30.0, 25.0, 10.0),
                 point=point, normal=normal, name="arm4.urdf", **kw)


def panda(point, normal, *, q_deg=(0.0, -20.0, 0.0, -130.0, 0.0, 110.0, 45.0), **kw) -> SpatialRobotSpec:
    return robot(panda_urdf(), tip="panda_link8", q_deg=q_deg,
                 torque_limit=(87, 87, 87, 87, 12, 12, 12), point=point, normal=normal,
                 name="panda", tip_offset=(0.0, 0.0, 0.1), **kw)


def ur5(point, normal, *, q_deg=(0.0, -60.0, 90.0, -120.0, -90.0, 0.0), **kw) -> SpatialRobotSpec:
    return robot(ur5_urdf(), tip="tool0", q_deg=q_deg, torque_limit=(150, 150, 150, 28, 28, 28),
                 point=point, normal=normal, name="ur5", **kw)


def kinova(point, normal, *, q_deg=(0.0, 200.0, 60.0, 30.0, 40.0, 50.0), **kw) -> SpatialRobotSpec:
    """The Kinova arm: three of its six chain joints are continuous (nq = 9, nv = 6)."""
    return robot(kinova_urdf(), tip="j2s6s200_end_effector", q_deg=q_deg,
                 torque_limit=(40, 80, 40, 20, 20, 20), point=point, normal=normal,
                 name="kinova", **kw)


BOX_INERTIA = ((0.012, 0.0, 0.0), (0.0, 0.009, 0.0), (0.0, 0.0, 0.015))


def case(robots, *, policy="optimal_wrench", torque_norm="l2", gravity=(0.0, 0.0, 0.0),
         velocity=(0.0,) * 6, mass=1.2, inertia=BOX_INERTIA, name="spatial") -> SpatialCaseSpec:
    return SpatialCaseSpec(robots=tuple(robots), object_mass=mass, object_inertia=inertia,
                           policy=policy, torque_norm=torque_norm, name=name,
                           gravity=tuple(gravity), object_velocity=tuple(velocity))


def three_arms_box(**kw) -> SpatialCaseSpec:
    """arm3, arm4 and arm3 pushing on three faces of a box (0.2 m cube)."""
    return case([arm3((-0.1, 0.0, 0.0), (1.0, 0.0, 0.0)),
                 arm4((0.1, 0.02, 0.01), (-1.0, 0.0, 0.0)),
                 arm3((0.0, 0.1, -0.02), (0.0, -1.0, 0.0), q_deg=(-30.0, 45.0, 40.0))], **kw)


def two_arms_squeeze(**kw) -> SpatialCaseSpec:
    """arm3 and arm4 squeezing a box from opposite faces (contacts on the x axis)."""
    return case([arm3((-0.1, 0.0, 0.0), (1.0, 0.0, 0.0)),
                 arm4((0.1, 0.0, 0.0), (-1.0, 0.0, 0.0))], **kw)


def panda_pair(**kw) -> SpatialCaseSpec:
    """Two Pandas squeezing a box, the second with its base turned by 180 deg."""
    return case([panda((-0.15, 0.0, 0.0), (1.0, 0.0, 0.0)),
                 panda((0.15, 0.0, 0.0), (-1.0, 0.0, 0.0), base_rpy_deg=(0.0, 0.0, 180.0))], **kw)


def bench_three(**kw) -> SpatialCaseSpec:
    """A Panda, a UR5 and arm4 around a box (the benchmark system)."""
    return case([panda((-0.15, 0.0, 0.0), (1.0, 0.0, 0.0)),
                 ur5((0.15, 0.03, 0.0), (-1.0, 0.0, 0.0), base_rpy_deg=(0.0, 0.0, 180.0)),
                 arm4((0.0, 0.15, 0.02), (0.0, -1.0, 0.0))], **kw)


def random_system(rng: np.random.Generator, *, m: int, policy="optimal_wrench", torque_norm="l2",
                  bias: bool = False, cones=("circular", "pyramid")) -> SpatialCaseSpec:
    """m arms (arm3/arm4 at random postures) on random faces of a box, random friction and
    cone kinds, optionally with gravity and a random twist."""
    faces = [((-0.1, 0, 0), (1, 0, 0)), ((0.1, 0, 0), (-1, 0, 0)), ((0, -0.1, 0), (0, 1, 0)),
             ((0, 0.1, 0), (0, -1, 0)), ((0, 0, -0.1), (0, 0, 1))]
    robots = []
    for i in range(m):
        p, n = faces[(i + int(rng.integers(5))) % 5] if i else faces[0]
        p = np.array(p, float) + rng.uniform(-0.04, 0.04, 3) * (np.array(n) == 0)
        n = np.array(n, float) + rng.normal(0, 0.15, 3)
        cone = str(rng.choice(cones))
        kw = dict(mu=float(rng.uniform(0.3, 0.9)), cone=cone,
                  pyramid_k=int(rng.integers(3, 7)) if cone == "pyramid" else 0,
                  base_rpy_deg=tuple(rng.uniform(-30, 30, 3)))
        if rng.random() < 0.5:
            r = arm3(p, n, q_deg=tuple(rng.uniform([-60, 15, 30], [60, 60, 100])), **kw)
        else:
            r = arm4(p, n, q_deg=tuple(rng.uniform([-60, 15, 30, -40], [60, 60, 100, 40])), **kw)
        robots.append(r)
    g = (0.0, 0.0, -9.81) if bias else (0.0, 0.0, 0.0)
    v = tuple(rng.normal(0, 0.3, 6)) if bias else (0.0,) * 6
    return case(robots, policy=policy, torque_norm=torque_norm, gravity=g, velocity=v,
                mass=float(rng.uniform(0.3, 1.5)))


# ----- an independent reference: cvxpy + Clarabel, one direction at a time --------------------
def tangents(n) -> tuple[np.ndarray, np.ndarray]:
    """t1 = unit projection of world z on the tangent plane (world x near the poles), t2 = n x t1."""
    n = np.asarray(n, float)
    a = np.array([1.0, 0, 0]) if abs(n[2]) > 1 - 1e-6 else np.array([0, 0, 1.0])
    t1 = a - (a @ n) * n
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def cross(r) -> np.ndarray:
    x, y, z = r
    return np.array([[0, -z, y], [z, 0, -x], [-y, x, 0.0]])


class SpatialReference:
    """The exact programs of a spatial case written out in the joint accelerations: for
    each robot qdd_i (n_i), f_i (3), with J_i qdd_i + Jdot_i qd_i = B_i u + c_i,
    tau_i = M_i qdd_i + h_i + J_i^T f_i, w_i = tau_i / taumax_i, the torque norm, the
    balance and the cones (circular: ||(t1.f, t2.f)|| <= mu n.f; pyramid: f = sum_j c_j e_j,
    c >= 0, edges e_j = n + mu (cos(2 pi j/K) t1 + sin(2 pi j/K) t2)). Arm data (M, J, h,
    Jdot qd, the contact's c) from the system (checked against Pinocchio's aba and finite
    differences in test_spatial_arms)."""

    def __init__(self, case):
        import cvxpy as cp
        from systems import CLARABEL_OPTS, norm_constraints
        self.cp, self.opts = cp, CLARABEL_OPTS
        sysm = case.system
        spec = case.spec
        self.spec = spec
        self.s = cp.Variable()
        self.d = cp.Parameter(6)
        self.u_fixed = cp.Parameter(6)
        self.t = cp.Variable()
        self.bound = cp.Parameter()
        m = spec.m
        g = np.asarray(spec.gravity, float)
        om = np.asarray(spec.object_velocity, float)[3:]
        self.f = [cp.Variable(3) for _ in range(m)]

        def constraints(u, *, norm_bound):
            cons, W = [], []
            for i, (arm, r) in enumerate(zip(sysm.arms, spec.robots)):
                qdd = cp.Variable(arm.n)
                p = np.asarray(r.point, float)
                B = np.hstack([np.eye(3), -cross(p)])
                c_i = np.cross(om, np.cross(om, p))
                if sysm.has_bias:
                    qd_term, h = sysm.bias[i].tip_bias_acceleration, sysm.bias[i].bias_torque
                else:
                    qd_term, h = np.zeros(3), np.zeros(arm.n)
                cons.append(arm.jacobian @ qdd + qd_term == B @ u + c_i)
                tau = arm.mass_matrix @ qdd + h + arm.jacobian.T @ self.f[i]
                W.append(cp.multiply(1.0 / arm.torque_limit, tau))
                n = np.asarray(r.normal, float) / np.linalg.norm(r.normal)
                t1, t2 = tangents(n)
                if r.cone == "circular":
                    cons.append(cp.norm(cp.hstack([t1 @ self.f[i], t2 @ self.f[i]])) <= r.mu * (n @ self.f[i]))
                    # implied for mu > 0; at mu = 0 the norm row alone lets the contact pull
                    cons.append(n @ self.f[i] >= 0)
                else:
                    a = 2 * np.pi * np.arange(r.pyramid_k) / r.pyramid_k
                    E = (n + r.mu * (np.cos(a)[:, None] * t1 + np.sin(a)[:, None] * t2)).T
                    cc = cp.Variable(r.pyramid_k, nonneg=True)
                    cons.append(self.f[i] == E @ cc)
            cons += norm_constraints(cp, spec.torque_norm, W, norm_bound)
            cons.append(sum(self.f) == spec.object_mass * (u[:3] - g))
            if spec.balance == "wrench":
                I0 = np.asarray(spec.object_inertia, float)
                cons.append(sum(cross(np.asarray(r.point, float)) @ fi for r, fi in zip(spec.robots, self.f))
                            == I0 @ u[3:] + np.cross(om, I0 @ om))
            return cons

        self.exit = cp.Problem(cp.Maximize(self.s), constraints(self.s * self.d, norm_bound=1.0) + [self.s >= 0])
        self.at = cp.Problem(cp.Minimize(self.t), constraints(self.u_fixed, norm_bound=self.t))
        normal = [np.asarray(r.normal, float) / np.linalg.norm(r.normal) for r in spec.robots]
        total_n = sum(n @ fi for n, fi in zip(normal, self.f))
        self.least = cp.Problem(cp.Minimize(total_n), constraints(self.u_fixed, norm_bound=self.t))
        self.tied = cp.Problem(cp.Minimize(self.t), constraints(self.u_fixed, norm_bound=self.t)
                               + [total_n <= self.bound])

    def _solve(self, prob):
        return S.solve_clarabel(self.cp, prob, self.opts)

    def radius(self, d) -> float:
        """The largest feasible s along d (0 when infeasible, inf when unbounded)."""
        self.d.value = np.asarray(d, float)
        status = self._solve(self.exit)
        if status in ("infeasible", "infeasible_inaccurate"):
            return 0.0
        if status in ("unbounded", "unbounded_inaccurate"):
            return np.inf
        assert status in ("optimal", "optimal_inaccurate"), status
        return max(float(self.s.value), 0.0)

    def norm_at(self, u) -> float:
        """The least torque norm at the point u (inf when no distribution exists)."""
        self.u_fixed.value = np.asarray(u, float)
        status = self._solve(self.at)
        if status in ("infeasible", "infeasible_inaccurate"):
            return np.inf
        assert status in ("optimal", "optimal_inaccurate"), status
        return float(self.t.value)

    def squeeze_norm(self, u, *, tie_rtol=1e-9) -> float:
        """min_squeeze at u: least total normal force, then the least norm among those."""
        self.u_fixed.value = np.asarray(u, float)
        self.t.value = None
        status = self._solve(self.least)
        if status in ("infeasible", "infeasible_inaccurate"):
            return np.inf
        sig = float(self.least.value)
        self.bound.value = sig + tie_rtol * max(abs(sig), 1e-3)
        status = self._solve(self.tied)
        assert status in ("optimal", "optimal_inaccurate"), status
        return float(self.t.value)
