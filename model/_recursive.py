"""Planar rigid-body dynamics of a serial chain: the articulated-body algorithm (ABA), O(n).

Featherstone's ABA (Rigid Body Dynamics Algorithms, 2008, ch. 7) in planar spatial algebra,
with every vector expressed in the car frame about its origin (no coordinate transforms between
bodies: joint axes are written in the car frame at the current configuration, and
``dS_i/dt = v_i x S_i``). Conventions:

* motion vector ``(omega, vx, vz)``: angular velocity (counter-clockwise positive) and the
  velocity of the body point passing through the origin; force vector ``(n, fx, fz)``: moment
  about the origin and force;
* a revolute joint at point r has ``S = (1, r_z, -r_x)``; a slider along unit d has
  ``S = (0, d_x, d_z)``;
* uniform fields (gravity, the floor's inertial load ``-m a_f``) enter as a fictitious
  acceleration of the base, ``a_0 = (0, a_f, g)``; body accelerations returned by
  :func:`forward_dynamics` have it removed again.

Cost: about 150 operations per joint, against O(n^3) for forming and solving the dense mass
matrix of the Lagrangian (the 13-DOF occupant: ~28 000 against ~2 500 SX instructions).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca


def crm(v):
    """Motion cross-product matrix: ``crm(v) @ m = v x m`` (planar)."""
    w, vx, vz = v[0], v[1], v[2]
    return ca.vertcat(ca.horzcat(0, 0, 0), ca.horzcat(vz, 0, -w), ca.horzcat(-vx, w, 0))


def crf(v):
    """Force cross-product matrix: ``crf(v) @ f = v x* f = -crm(v)^T f``."""
    return -crm(v).T


def spatial_inertia(mass, inertia_cog, cog):
    """Spatial inertia about the origin of a body with ``mass``, ``inertia_cog`` (about its CoG)
    and CoG position ``cog`` (2-vector)."""
    cx, cz = cog[0], cog[1]
    return ca.vertcat(ca.horzcat(inertia_cog + mass * (cx ** 2 + cz ** 2), -mass * cz, mass * cx),
                      ca.horzcat(-mass * cz, mass, 0),
                      ca.horzcat(mass * cx, 0, mass))


def revolute_axis(point):
    """Motion subspace of a revolute joint at ``point`` (car frame)."""
    return ca.vertcat(1, point[1], -point[0])


def slider_axis(dx, dz):
    """Motion subspace of a slider along the fixed unit direction (dx, dz)."""
    return ca.vertcat(0, dx, dz)


@dataclass(frozen=True)
class ChainDynamics:
    """Result of :func:`forward_dynamics`: joint accelerations, and per joint the body's spatial
    velocity and (true, car-frame) spatial acceleration."""

    qdd: ca.SX
    velocities: tuple
    accelerations: tuple

    def point_acceleration(self, body: int, point):
        """Car-frame acceleration (2-vector) of the body-fixed ``point`` of body ``body``."""
        v, a = self.velocities[body], self.accelerations[body]
        r_perp = ca.vertcat(-point[1], point[0])
        v_point = v[1:] + v[0] * r_perp
        return a[1:] + a[0] * r_perp + v[0] * ca.vertcat(-v_point[1], v_point[0])


def point_force(point, force):
    """Spatial force (about the origin) of ``force`` (2-vector) applied at ``point``."""
    return ca.vertcat(point[0] * force[1] - point[1] * force[0], force[0], force[1])


def forward_dynamics(axes, inertias, qd, tau, base_acceleration, external=None) -> ChainDynamics:
    """Joint accelerations of a serial chain (joint i moves body i; body i's parent is i-1,
    body -1 the fixed base) under generalized forces ``tau`` and spatial forces ``external``.

    axes: motion subspaces S_i (3-vectors, current configuration); inertias: spatial inertias
    about the origin (3x3; zero for massless intermediate bodies such as the sliders of a
    floating base); qd, tau: joint rates and generalized forces (the same coordinates);
    base_acceleration: the fictitious base acceleration of the uniform fields, ``(0, a_f, g)``;
    external: {body index: spatial force on that body (see :func:`point_force`)}.

    The articulated inertias are symmetric: they are carried as their six distinct entries,
    which saves a third of the operations of the tip-to-base pass.
    """
    n = len(axes)
    external = external or {}
    v, c, IA, pA = [], [], [], []
    v_parent = ca.SX.zeros(3)
    for i in range(n):
        vj = axes[i] * qd[i]
        vi = v_parent + vj
        v.append(vi)
        c.append(ca.mtimes(crm(vi), vj))
        IA.append(_Sym3.of(inertias[i]))
        pA.append(ca.mtimes(crf(vi), ca.mtimes(inertias[i], vi)) - external.get(i, 0))
        v_parent = vi
    U, D_inv, u = [None] * n, [None] * n, [None] * n
    for i in reversed(range(n)):
        U[i] = IA[i].times(axes[i])
        D_inv[i] = 1 / ca.dot(axes[i], U[i])
        u[i] = tau[i] - ca.dot(axes[i], pA[i])
        if i > 0:
            W = U[i] * D_inv[i]
            Ia = IA[i].minus_outer(U[i], W)
            pa = pA[i] + Ia.times(c[i]) + W * u[i]
            IA[i - 1] = IA[i - 1].plus(Ia)
            pA[i - 1] = pA[i - 1] + pa
    qdd = ca.SX.zeros(n)
    acc = []
    a_parent = ca.SX(base_acceleration)
    for i in range(n):
        a_prime = a_parent + c[i]
        qdd[i] = (u[i] - ca.dot(U[i], a_prime)) * D_inv[i]
        a_parent = a_prime + axes[i] * qdd[i]
        acc.append(a_parent - base_acceleration)
    return ChainDynamics(qdd, tuple(v), tuple(acc))


_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


class _Sym3:
    """A symmetric 3x3 matrix as its six upper-triangle entries (SX scalars)."""

    def __init__(self, entries):
        self.e = dict(zip(_UPPER, entries))

    @classmethod
    def of(cls, matrix):
        return cls([matrix[i, j] for i, j in _UPPER])

    def __getitem__(self, ij):
        i, j = ij
        return self.e[(i, j) if i <= j else (j, i)]

    def times(self, x):
        return ca.vertcat(*[sum(self[i, j] * x[j] for j in range(3)) for i in range(3)])

    def minus_outer(self, a, b):
        """self - a b^T, for a b^T symmetric (b a multiple of a)."""
        return _Sym3([self[i, j] - a[i] * b[j] for i, j in _UPPER])

    def plus(self, other):
        return _Sym3([self[i, j] + other[i, j] for i, j in _UPPER])
