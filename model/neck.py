"""The head and cervical chain on a prescribed T1 motion: the occupant's neck as a component.

For component validation against head-neck tests driven at T1 (Stemper et al. 2004, PMHS
head-neck preparations; docs/validation.md): the same occupant definition and the same laws as
the seat model, nothing copied. From the occupant (``model/occupants/<name>.toml``): the design
posture of T1, the eight cervical joints C7/T1 ... OC/C1, the CoGs of C7 ... C1 and the head;
their masses and inertias (``occupant.*`` parameters, with the calibrated defaults of
``model/calibrated.toml``). From ``model/occupant.py``: the joint law
(:func:`~seattune.model.occupant.joint_torque`) and the neck-muscle law
(:func:`~seattune.model.occupant.muscle_torque`). From ``model/_recursive.py``: the
articulated-body algorithm.

The base (T1, the thorax) is prescribed: it translates along the car x axis with the
acceleration ``a_T1(t)`` (forward positive), its rotation and height held. The equations are
written in the frame translating with T1 (x forward, z up, origin the seat model's recliner
pivot at T0), so the base's motion enters as a fictitious base acceleration ``(0, a_T1, g)``,
as the floor's does in the seat model. Gravity is on (``occupant.gravity``); as in the seat
model a constant torque on each joint (the same pre-load: resting tone) makes the design
posture a static equilibrium, so nothing moves before the pulse.

Coordinates: the eight joint angles (rad, from the design posture, counter-clockwise =
extension positive), C7/T1 first. States ``q.q_<joint>`` then ``qd.q_<joint>``. The signatures
of ``rhs`` and ``output_fn`` are the seat model's, so the seat model's RK4
(:mod:`seattune.simulation.integrator`) integrates it unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca

from seattune.model import _recursive, occupant
from seattune.model._planar import rot, vec
from seattune.model._smooth import Switches
from seattune.model.parameters import Parameter

CHAIN = tuple(s for s in occupant.SEGMENTS if s.name in (*occupant.VERTEBRAE, "head"))
"""The bodies above T1, C7 first: joint i (``occupant.NECK_JOINTS[i]``) moves body i."""

OUTPUTS = ("head_t1_angle_deg", "head_t1_retraction_mm",
           *(f"{j.lower()}_deg" for j in occupant.NECK_JOINTS), "t1_ax_m_s2")
"""Head rotation relative to T1 (extension positive); head CoG x relative to T1 along the car x
axis, from its initial position (rearward negative); each cervical joint's angle (extension
positive, ``c7t1_deg`` ... ``occ1_deg``); the applied T1 acceleration."""


@dataclass(frozen=True)
class NeckModel:
    """The head-neck chain on a prescribed T1 (module docstring). ``rhs(x, p, t, a_T1)`` ->
    (xdot, 0) and ``output_fn(x, p, t, a_T1, v_T1)`` -> the OUTPUTS, as the seat model's."""

    occupant: str
    states: tuple[str, ...]
    parameters: tuple[Parameter, ...]
    outputs: tuple[str, ...]
    rhs: ca.Function = field(repr=False)
    output_fn: ca.Function = field(repr=False)
    exact_substeps: tuple = ()

    @property
    def n_states(self) -> int:
        return len(self.states)


def neck_parameters(occupant_name: str = occupant.DEFAULT_OCCUPANT) -> tuple[Parameter, ...]:
    """The occupant's parameters (``occupant.*``) with the seat model's defaults (calibrated
    values of ``model/calibrated.toml`` included): the neck model's parameter vector."""
    from seattune.model.system import model_parameters

    return tuple(p for p in model_parameters("passive", occupant_name=occupant_name)
                 if p.name.startswith("occupant."))


def build_neck_model(occupant_name: str = occupant.DEFAULT_OCCUPANT) -> NeckModel:
    """The head-neck model of occupant ``occupant_name`` (module docstring)."""
    occ = occupant.load_occupant(occupant_name)
    params = neck_parameters(occupant_name)
    p_sym = ca.SX.sym("p", len(params))
    p = {prm.name: p_sym[i] for i, prm in enumerate(params)}
    joints = occupant.NECK_JOINTS
    n = len(joints)
    x = ca.SX.sym("x", 2 * n)
    q, qd = x[:n], x[n:]
    t, a_t1, v_t1 = ca.SX.sym("t"), ca.SX.sym("a_f"), ca.SX.sym("v_f")
    P = occ.posture

    def kinematics(qv):
        """Rotations, joint points and CoGs of the chain's bodies at joint angles ``qv``."""
        rots, bases, cogs = [], [], []
        for i, segm in enumerate(CHAIN):
            rots.append(ca.sum1(qv[:i + 1]))
            if i == 0:
                bases.append(vec(*P[segm.base]))
            else:
                prev = CHAIN[i - 1]
                d = (P[segm.base][0] - P[prev.base][0], P[segm.base][1] - P[prev.base][1])
                bases.append(bases[-1] + ca.mtimes(rot(rots[-2]), vec(*d)))
            d = (P[segm.cog][0] - P[segm.base][0], P[segm.cog][1] - P[segm.base][1])
            cogs.append(bases[-1] + ca.mtimes(rot(rots[-1]), vec(*d)))
        return rots, bases, cogs

    rots, bases, cogs = kinematics(q)
    g = p["occupant.gravity"]
    masses = [p[f"occupant.{s.name}.mass"] for s in CHAIN]
    # pre-load: cancels gravity at the design posture (q = 0), as in the seat model
    z_m = sum(m * c[1] for m, c in zip(masses, cogs))
    q_pre = ca.substitute(g * ca.gradient(z_m, q), q, ca.DM.zeros(n))
    head_rate = ca.sum1(qd)  # the head's rotation rate relative to T1
    tau_muscle = occupant.muscle_torque(p, t, head_rate, Switches(0.0))
    tau = ca.vertcat(*[occupant.joint_torque(p, j, q[i], qd[i]) + tau_muscle for i, j in enumerate(joints)]) + q_pre
    axes = [_recursive.revolute_axis(b) for b in bases]
    inertias = [_recursive.spatial_inertia(m, p[f"occupant.{s.name}.inertia"], c)
                for s, m, c in zip(CHAIN, masses, cogs)]
    chain = _recursive.forward_dynamics(axes, inertias, qd, tau, ca.vertcat(0, a_t1, g))
    xdot = ca.vertcat(qd, chain.qdd)
    rhs = ca.Function("neck_rhs", [x, p_sym, t, a_t1], [xdot, ca.SX(0)], ["x", "p", "t", "a_f"], ["xdot", "w"])
    head0 = P[CHAIN[-1].cog][0]  # the head CoG at the design posture (car x, m)
    deg = 180.0 / math.pi
    y = ca.vertcat(rots[-1] * deg, (cogs[-1][0] - head0) * 1000.0, q * deg, a_t1)
    out = ca.Function("neck_outputs", [x, p_sym, t, a_t1, v_t1], [y], ["x", "p", "t", "a_f", "v_f"], ["y"])
    states = (*(f"q.q_{j}" for j in joints), *(f"qd.q_{j}" for j in joints))
    return NeckModel(occupant=occupant_name, states=states, parameters=params, outputs=OUTPUTS,
                     rhs=rhs, output_fn=out)
