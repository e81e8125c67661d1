"""Plant models: the two-link revolute robot of (3-43), (4-41)/(4-42) and (6-52)."""
from __future__ import annotations

from typing import NamedTuple

import math


from .base import Block, Kernels, Port, as_array, as_gain_vector, require_positive


def robot_mass_matrix(q2: float, p1: float, p2: float, p3: float):
    """M(q) entries (m11, m12, m22) of (3-43)."""
    c2 = math.cos(q2)
    return p1 + 2.0 * p3 * c2, p2 + p3 * c2, p2


# ------------------------------------------------------------------ kernels (see blocks.base)
def two_link_robot_output(t, x, u, y, p, w):
    """y = (x = [q; q'], q, q')."""
    q, dq = x
    q1, q2 = q.tolist()
    dq1, dq2 = dq.tolist()
    yx, yq, ydq = y
    yx[0] = q1
    yx[1] = q2
    yx[2] = dq1
    yx[3] = dq2
    yq[0] = q1
    yq[1] = q2
    ydq[0] = dq1
    ydq[1] = dq2


class RobotParams(NamedTuple):
    """``p`` of ``two_link_robot``'s kernels: the inertia parameters ``p1``, ``p2``, ``p3``,
    viscous ``fd1``, ``fd2`` and Coulomb ``fs1``, ``fs2`` friction per joint."""

    p1: float
    p2: float
    p3: float
    fd1: float
    fd2: float
    fs1: float
    fs2: float


def two_link_robot_derivative(t, x, u, dx, p, w):
    """q'' = M(q)^-1 (u - tau_d - Vm(q, q') q' - Fd q' - Fs tanh(q')), (3-43)."""
    p1, p2, p3, fd1, fd2, fs1, fs2 = p.p1, p.p2, p.p3, p.fd1, p.fd2, p.fs1, p.fs2
    q, dq = x
    uu, td = u
    q1, q2 = q.tolist()
    dq1, dq2 = dq.tolist()
    u1, u2 = uu.tolist()
    td1, td2 = td.tolist()
    s2 = math.sin(q2)
    m11, m12, m22 = robot_mass_matrix(q2, p1, p2, p3)
    # rhs = u - tau_d - Vm q' - Fd q' - Fs tanh(q')
    r1 = (u1 - td1 + p3 * s2 * dq2 * dq1 + p3 * s2 * (dq1 + dq2) * dq2
          - fd1 * dq1 - fs1 * math.tanh(dq1))
    r2 = u2 - td2 - p3 * s2 * dq1 * dq1 - fd2 * dq2 - fs2 * math.tanh(dq2)
    det = m11 * m22 - m12 * m12
    dqv, ddq = dx
    dqv[0] = dq1
    dqv[1] = dq2
    ddq[0] = (m22 * r1 - m12 * r2) / det
    ddq[1] = (m11 * r2 - m12 * r1) / det


def nominal_mass(q2, p1, p2, p3):
    """M(q) entries (m11, m12, m22), det M and whether M is invertible there (det M > 1e-9
    (m11 m22 + m12^2)); the kernel form of ``nominal_mass_matrix``."""
    m11, m12, m22 = robot_mass_matrix(q2, p1, p2, p3)
    det = m11 * m22 - m12 * m12
    return m11, m12, m22, det, det > 1e-9 * (m11 * m22 + m12 * m12)


def nominal_mass_matrix(block: Block, t: float, q2: float):
    """M(q) entries (m11, m12, m22, det M) from ``block.p1, p2, p3`` (a controller's or an
    observer's nominal model, Assumption 5.2), refusing a q where M is singular or indefinite
    (det M = p1 p2 - p2^2 - p3^2 cos^2 q2 <= 1e-9 (m11 m22 + m12^2)): then G = M^-1 does not
    exist, and the error names the block, the parameter, the measured q2 and the time."""
    m11, m12, m22, det, ok = nominal_mass(q2, block.p1, block.p2, block.p3)
    if not ok:
        raise block.param_error(
            "p1", f"(with p2 = {block.p2:g}, p3 = {block.p3:g}) makes the nominal M(q) "
                  f"singular or indefinite (det M = {det:.3g}) "
                  f"at the measured q2 = {q2:.6g} rad, t = {t:.6g} s, so G = M^-1 does not "
                  "exist there; need p1 p2 - p2^2 - p3^2 cos(q2)^2 > 0")
    return m11, m12, m22, det


class TwoLinkRobot(Block):
    """Two-link revolute robot  M(q) q'' + Vm(q, q') q' + Fd q' + Fs(q') + tau_d = u.

    Equations
    ---------
    (3-43), (4-41)/(4-42), (6-52):
    M = [[p1 + 2 p3 c2, p2 + p3 c2], [p2 + p3 c2, p2]],
    Vm = [[-p3 s2 q2', -p3 s2 (q1' + q2')], [p3 s2 q1', 0]],
    Fd = diag(fd), Fs(q') = diag(fs) tanh(q').

    Ports
    -----
    u : (2,) Nm, joint torques.  tau_d : (2,) Nm, disturbance (optional, zero if unconnected).
    x : (4,) [q; q'] (rad, rad/s).  q : (2,) rad.  dq : (2,) rad/s.

    States
    ------
    q : (2,) rad.  dq : (2,) rad/s.

    Parameters
    ----------
    p1, p2, p3 : kg m^2, positive (3.473, 0.196, 0.242).
    fd : (2,) N m s, dynamic friction diagonal (5.3, 1.1).
    fs : (2,) N m, static friction diagonal (0 = off; chapters 4-5 use 8.45, 2.35).
    q0, dq0 : (2,) initial positions / velocities.

    Choices
    -------
    Static friction is smoothed as fs*tanh(q') exactly as printed in 4.6 (``params.fs``); the
    disturbance enters on the left-hand side as in (3-43) (``tau_d`` port).
    """

    in_ports = {"u": Port(2, "N*m"), "tau_d": Port(2, "N*m", optional=True)}
    out_ports = {"x": Port(4, "rad|rad/s"), "q": Port(2, "rad"), "dq": Port(2, "rad/s")}
    states = {"q": 2, "dq": 2}
    feedthrough = {}
    kernels = Kernels(output=two_link_robot_output, derivative=two_link_robot_derivative)

    def __init__(self, *, p1: float = 3.473, p2: float = 0.196, p3: float = 0.242,
                 fd=(5.3, 1.1), fs=(0.0, 0.0), q0=(0.0, 0.0), dq0=(0.0, 0.0)):
        for k, v in (("p1", p1), ("p2", p2), ("p3", p3)):
            require_positive(self, k, v)
        if p1 * p2 - p2 * p2 - p3 * p3 <= 0:
            raise self.param_error("p1", "with p2, p3 makes M(q) singular for some q "
                                         "(need p1 p2 - p2^2 - p3^2 > 0)")
        self.p1, self.p2, self.p3 = float(p1), float(p2), float(p3)
        self.fd = as_gain_vector(self, "fd", fd, 2)
        self.fs = as_gain_vector(self, "fs", fs, 2)
        require_positive(self, "fd", self.fd, strict=False)
        require_positive(self, "fs", self.fs, strict=False)
        self.q0 = as_array(self, "q0", q0, (2,))
        self.dq0 = as_array(self, "dq0", dq0, (2,))
        self.kernel_params = RobotParams(self.p1, self.p2, self.p3, *map(float, self.fd),
                                         *map(float, self.fs))

    def start(self, t0, rng):
        return {"q": self.q0, "dq": self.dq0}
