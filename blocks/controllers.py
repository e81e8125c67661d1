"""Controllers: the joint-space PD law (chapters 4, 6 baselines) and the RISE + DNN controller of
chapter 3 (Figure 3-2)."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import (Block, Kernels, Port, as_array, as_gain_vector, as_positive_floats,
                   require_hurwitz, require_positive)
from .kernelops import dot_into
from .nn import hidden_layer
from .nnkernels import ACTIVATION_KIND, activation_into
from .plants import robot_mass_matrix


# ------------------------------------------------------------------ kernels (see blocks.base)
def pd_controller_output(t, x, u, y, p, w):
    """u = -kp (q - q_d) - kd (dq - dq_d), per joint."""
    kp1, kp2, kd1, kd2 = p
    q, dq, qd, dqd = u
    q1, q2 = q.tolist()                 # plain floats: ~2x faster than numpy scalars
    w1, w2 = dq.tolist()
    r1, r2 = qd.tolist()
    s1, s2 = dqd.tolist()
    out = y[0]
    out[0] = -kp1 * (q1 - r1) - kd1 * (w1 - s1)
    out[1] = -kp2 * (q2 - r2) - kd2 * (w2 - s2)


class RiseParams(NamedTuple):
    """``p`` of ``rise_controller``'s kernels, per joint 1, 2: the gains ``k``, ``alpha``
    (``a``), ``k alpha_r`` (``kar``), ``beta1`` (``b``), the entries of A1, A2 (row major),
    the robot's ``p1``, ``p2``, ``p3`` and the activation ``kind``."""

    k1: float
    k2: float
    a1: float
    a2: float
    kar1: float
    kar2: float
    b1: float
    b2: float
    A1_11: float
    A1_12: float
    A1_21: float
    A1_22: float
    A2_11: float
    A2_12: float
    A2_21: float
    A2_22: float
    p1: float
    p2: float
    p3: float
    kind: int


class RiseWork(NamedTuple):
    """``w``: scratch ``xi`` = V^T x_d (L), ``sig`` (L+1) and ``nn`` = W^T sigma (2)."""

    xi: Any
    sig: Any
    nn: Any


def rise_e2(xm, xd, a1, a2):
    """e2 = e1' + alpha e1 per joint, e1 = q - q_d, from x = [q; q'] and x_d."""
    q1, q2, dq1, dq2 = xm.tolist()
    qd1, qd2, dqd1, dqd2 = xd.tolist()
    return dq1 - dqd1 + a1 * (q1 - qd1), dq2 - dqd2 + a2 * (q2 - qd2)


def rise_controller_output(t, x, u, y, p, w):
    """u = M(x) {q_d'' - A1 q_d - A2 q_d' - W^T sigma(V^T x_d) - mu}, mu = k e2 + nu; u_nn."""
    k1, k2, a1, a2, p1, p2, p3, kind = p.k1, p.k2, p.a1, p.a2, p.p1, p.p2, p.p3, p.kind
    A1_11, A1_12, A1_21, A1_22 = p.A1_11, p.A1_12, p.A1_21, p.A1_22
    A2_11, A2_12, A2_21, A2_22 = p.A2_11, p.A2_12, p.A2_21, p.A2_22
    xi, sig, nn = w.xi, w.sig, w.nn
    xm, xd, ddqd, W, V = u
    yu, ynn = y
    dot_into(xd, V, xi)
    activation_into(kind, xi, sig)
    dot_into(sig, W, nn)
    nn1, nn2 = nn.tolist()
    q2 = float(xm[1])
    qd1, qd2, dqd1, dqd2 = xd.tolist()
    dd1, dd2 = ddqd.tolist()
    e21, e22 = rise_e2(xm, xd, a1, a2)
    (nu,) = x
    n1, n2 = nu.tolist()
    mu1 = k1 * e21 + n1
    mu2 = k2 * e22 + n2
    ff1 = dd1 - A1_11 * qd1 - A1_12 * qd2 - A2_11 * dqd1 - A2_12 * dqd2
    ff2 = dd2 - A1_21 * qd1 - A1_22 * qd2 - A2_21 * dqd1 - A2_22 * dqd2
    m11, m12, m22 = robot_mass_matrix(q2, p1, p2, p3)
    v1, v2 = ff1 - nn1 - mu1, ff2 - nn2 - mu2
    yu[0] = m11 * v1 + m12 * v2
    yu[1] = m12 * v1 + m22 * v2
    ynn[0] = -(m11 * nn1 + m12 * nn2)
    ynn[1] = -(m12 * nn1 + m22 * nn2)


def rise_controller_derivative(t, x, u, dx, p, w):
    """nu' = k alpha_r e2 + beta1 sgn(e2), sgn(0) = 0."""
    a1, a2, kar1, kar2, b1, b2 = p.a1, p.a2, p.kar1, p.kar2, p.b1, p.b2
    e21, e22 = rise_e2(u[0], u[1], a1, a2)
    dnu = dx[0]
    dnu[0] = kar1 * e21 + (b1 if e21 > 0.0 else (-b1 if e21 < 0.0 else 0.0))
    dnu[1] = kar2 * e22 + (b2 if e22 > 0.0 else (-b2 if e22 < 0.0 else 0.0))


class PDController(Block):
    """Joint-space PD law  u = -kp (q - q_d) - kd (dq - dq_d).

    Equations
    ---------
    Section 4.6 (stabilising sign): u = -Kp e - Kd e', e = q - q_d, Kp, Kd diagonal.

    Ports
    -----
    q : (2,) rad, measured joint positions.  dq : (2,) rad/s, joint velocities (true, estimated
    or numerically differentiated: whatever is wired in).  q_d : (2,) rad, desired positions.
    dq_d : (2,) rad/s, desired velocities.  u : (2,) N m, joint torques (direct feedthrough of
    all four inputs).

    States
    ------
    None.

    Parameters
    ----------
    kp : scalar or (2,) or diag(2x2), N m/rad, positive proportional gain (per joint).
    kd : scalar or (2,) or diag(2x2), N m s/rad, non-negative derivative gain (per joint).

    Choices
    -------
    Section 4.6 prints u = 20(x - x_d) + 10(x' - x_d'), which is positive feedback for
    e = x - x_d; this block always uses the stabilising sign u = -kp e - kd e' (not a YAML
    option). The velocity source is a wiring choice of the diagram (``dq`` port).
    """

    in_ports = {"q": Port(2, "rad"), "dq": Port(2, "rad/s"),
                "q_d": Port(2, "rad"), "dq_d": Port(2, "rad/s")}
    out_ports = {"u": Port(2, "N*m")}
    states = {}
    feedthrough = {"u": ("q", "dq", "q_d", "dq_d")}
    kernels = Kernels(output=pd_controller_output)

    def __init__(self, *, kp=20.0, kd=10.0):
        self.kp = as_gain_vector(self, "kp", kp, 2)
        self.kd = as_gain_vector(self, "kd", kd, 2)
        require_positive(self, "kp", self.kp)
        require_positive(self, "kd", self.kd, strict=False)
        self.kernel_params = (*map(float, self.kp), *map(float, self.kd))


class RISEController(Block):
    """RISE + DNN tracking controller of section 3.5 (Figure 3-2), integrated RISE form.

    Equations
    ---------
    (3-16), (3-17) in the section 3.5 form, x = [q; q'], x_d = [q_d; q_d']:

        u    = M(x) { Lambda (x_d' - As x_d) - W^T sigma(V^T x_d) - mu },  Lambda = [alpha I, I],
        e1   = q - q_d,  e2 = e1' + alpha e1,  r = e2' + alpha_r e2   (unmeasurable),
        mu'  = k r + beta1 sgn(e2), integrated without accelerations as
        mu(t) = k e2(t) + nu(t),   nu' = k alpha_r e2 + beta1 sgn(e2),  nu(0) = -k e2(0),
    so that mu(0) = 0.

    Since x_d' = [q_d'; q_d''] and As = [[0, I], [A1, A2]], the feedforward is
    Lambda (x_d' - As x_d) = q_d'' - A1 q_d - A2 q_d' (the alpha block of Lambda multiplies
    q_d' - q_d' = 0).

    Ports
    -----
    x : (4,) [rad, rad/s], measured plant state [q; q'].
    x_d : (4,) [rad, rad/s], desired state [q_d; q_d'].  ddq_d : (2,) rad/s^2, q_d''.
    W_hat : (L+1, 2), V_hat : (4, L): the identifier's current weight estimates.
    u : (2,) N m, control torque.  u_nn : (2,) N m, its NN feedforward part
    -M(x) W^T sigma(V^T x_d) (Figure 3-6).  Both are direct feedthrough of all inputs.

    States
    ------
    nu : (2,) the integral part of mu (nu(0) = -k e2(0)).

    Parameters
    ----------
    k : (2,) positive RISE gain (section 3.5: diag(10, 15)).
    alpha : (2,) 1/s, positive, in e2 = e1' + alpha e1 (and Lambda).
    alpha_r : (2,) 1/s, positive, in r = e2' + alpha_r e2.
    beta1 : scalar or (2,), positive sign gain (25).
    A1, A2 : (2, 2), the lower row of As (must equal the identifier's; As Hurwitz).
    L : int hidden neurons, activation : "sigmoid"/"tanh" (must match the identifier).
    L, activation, A1 and A2 must equal those of the block driving ``W_hat`` / ``V_hat``
    (``couplings``, checked when the diagram is compiled).
    e2_0 : (2,) e2(0), or null (default): taken from the inputs at the start time.
    p1, p2, p3 : kg m^2, the known inertia parameters of M(q).

    Choices
    -------
    * alpha = diag(10, 35, 25, 5) of section 3.5 has four numbers for the two alphas of
      e2 = e1' + alpha e1 and r = e2' + alpha e2: the first two are alpha (per joint, in e2 and
      Lambda; ``alpha: [10, 35]``), the last two alpha_r (per joint, in r, hence in the
      integral k alpha_r e2; ``alpha_r: [25, 5]``). Setting alpha_r = alpha gives the
      single-alpha form of the text's equations. (Reading the four numbers as A1, A2 of As
      was considered and rejected: the text calls them controller gains.)
    * mu of (3-17) needs r (accelerations): the standard integrated RISE form above is used;
      e2(0) is read from the inputs x(0), x_d(0) at the start time (``initialize`` hook of the
      block contract), so mu(0) = 0 whatever the initial conditions; ``e2_0`` overrides it.
    * The feedforward uses the exact Lambda (x_d' - As x_d) with x_d' = [x_d[2:]; ddq_d]
      (``ddq_d`` port), As from ``A1``/``A2`` (default -I, -2I as in the identifier).
    * u_nn is the NN term as it enters u (with the sign and M(x)), in N m.
    * Couplings: (3-2) writes the plant as x' = As x + W^T sigma(V^T x) + ..., with the
      identifier's As and network, and (3-15)-(3-18) cancel that model with this block's
      -As x_d and W^T sigma(V^T x_d): A1, A2, L and activation must be the identifier's. The
      inertia parameters p1, p2, p3 are not coupled: both blocks use the known M(q) of the
      plant (Assumption 3.1), and a model-error study may change them on purpose.
    * sgn(0) = 0.
    """

    in_ports = {"x": Port(4, "rad|rad/s"), "x_d": Port(4, "rad|rad/s"),
                "ddq_d": Port(2, "rad/s^2"), "W_hat": Port(("L1", 2)), "V_hat": Port((4, "L"))}
    out_ports = {"u": Port(2, "N*m"), "u_nn": Port(2, "N*m")}
    states = {"nu": 2}
    feedthrough = {"u": ("x", "x_d", "ddq_d", "W_hat", "V_hat"),
                   "u_nn": ("x", "x_d", "W_hat", "V_hat")}
    couplings = {"W_hat": ("A1", "A2", "L", "activation"),
                 "V_hat": ("A1", "A2", "L", "activation")}
    coupling_reasons = {p: "(3-2) models the plant with the identifier's As and network "
                           "sigma(V^T .); (3-15)-(3-18) cancel it with the same As and sigma"
                        for p in couplings}
    kernels = Kernels(output=rise_controller_output, derivative=rise_controller_derivative)

    def __init__(self, *, k=(10.0, 15.0), alpha=(10.0, 35.0), alpha_r=(25.0, 5.0),
                 beta1=25.0, A1=-1.0, A2=-2.0, L: int = 15, activation: str = "sigmoid",
                 e2_0=None, p1: float = 3.473, p2: float = 0.196, p3: float = 0.242):
        self.k = as_gain_vector(self, "k", k, 2)
        self.alpha = as_gain_vector(self, "alpha", alpha, 2)
        self.alpha_r = as_gain_vector(self, "alpha_r", alpha_r, 2)
        self.beta1 = as_gain_vector(self, "beta1", beta1, 2)
        for name in ("k", "alpha", "alpha_r", "beta1"):
            require_positive(self, name, getattr(self, name))
        self.A1 = as_array(self, "A1", A1, (2, 2))
        self.A2 = as_array(self, "A2", A2, (2, 2))
        self.As = np.block([[np.zeros((2, 2)), np.eye(2)], [self.A1, self.A2]])
        require_hurwitz(self, "A1", self.As)
        self.act = hidden_layer(self, L, activation)
        self.L, self.activation = self.act.L, self.act.kind
        self.L1 = self.L + 1
        self.e2_0 = None if e2_0 is None else as_array(self, "e2_0", e2_0, (2,))
        self.p1, self.p2, self.p3 = as_positive_floats(self, p1=p1, p2=p2, p3=p3)
        # the kernels' parameter tuple and scratch (see rise_controller_output)
        self.kernel_params = RiseParams(
            *map(float, self.k), *map(float, self.alpha),
            *map(float, self.k * self.alpha_r), *map(float, self.beta1),
            *map(float, self.A1.ravel()), *map(float, self.A2.ravel()),
            p1=self.p1, p2=self.p2, p3=self.p3, kind=ACTIVATION_KIND[self.act.kind])
        self.kernel_work = RiseWork(xi=np.empty(self.L), sig=np.empty(self.L1),
                                    nn=np.empty(2))

    def start(self, t0, rng):
        return {"nu": -self.k * (self.e2_0 if self.e2_0 is not None else 0.0)}

    def initialize(self, t0, x, u):
        """nu(0) = -k e2(0) from the initial inputs, so that mu(0) = 0."""
        if self.e2_0 is None:
            x[0][:] = -self.k * np.array(rise_e2(u[0], u[1], *self.alpha.tolist()))
