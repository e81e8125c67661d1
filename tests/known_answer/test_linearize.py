"""linearize against systems whose linearisation is known: python-control's feedback of the same
blocks, the analytic Jacobian of the robot under PD, the section 4.6 estimators' transfer
functions, and a sampled-data loop against its zero-order-hold discretisation."""
from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest
import sympy as sp

from fmuloop.errors import LinearizationError
from fmuloop.runner.app.api import load_diagram
from fmuloop.runner.app.linearize import linearize, linearize_diagram

DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"

A_P = [[0, 1], [-2, -3]]
B_P = [[0], [1]]
C_P = [[1, 0]]


def loop(plant: dict, feedback: dict, stop=1.0, step=1e-3):
    """r -> e = r - K y -> plant -> y, K in the feedback path."""
    return load_diagram({
        "simulation": {"stop_time": stop, "step": step},
        "blocks": {"r": {"type": "constant", "params": {"value": [0]}},
                   "e": {"type": "sum", "params": {"signs": "+-"}},
                   "P": plant, "K": feedback},
        "connections": ["r.y -> e.in1", "K.y -> e.in2", "e.y -> P.u", "P.y -> K.u"]})


def test_state_space_in_feedback_with_a_gain_equals_control_feedback():
    d = loop({"type": "state_space", "params": {"A": A_P, "B": B_P, "C": C_P}},
             {"type": "gain", "params": {"k": 5}})
    lin = linearize_diagram(d, ["e.in1"], ["P.y"])
    want = control.feedback(control.ss(A_P, B_P, C_P, 0), 5)
    for got, ref in zip((lin.sys.A, lin.sys.B, lin.sys.C, lin.sys.D),
                        (want.A, want.B, want.C, want.D)):
        assert np.abs(np.asarray(got) - np.asarray(ref)).max() < 1e-9
    assert lin.exact == ["e", "P", "K"]             # all give linear_model(): no differences
    assert lin.sys.input_labels == ["e:in1[0]"] and lin.sys.output_labels == ["P:y[0]"]
    assert lin.states == ["P.x[0]", "P.x[1]"]


def test_transfer_function_controller_loop_matches_control_feedback_response():
    d = loop({"type": "transfer_function", "params": {"tf": "1/(s**2 + 3*s + 2)"}},
             {"type": "transfer_function", "params": {"tf": "4*(s+1)/(s+5)"}})
    sys = linearize(d, ["e.in1"], ["P.y"])
    want = control.feedback(control.tf([1], [1, 3, 2]), control.tf([4, 4], [1, 5]))
    w = np.logspace(-2, 3, 40)
    assert np.abs(sys(1j * w) - want(1j * w)).max() < 1e-9
    assert np.allclose(np.sort_complex(sys.poles()), np.sort_complex(want.poles()), atol=1e-9)


def robot_under_pd_jacobian():
    """The Jacobian of (3-43) with friction under u = -kp (q - q_d) - kd (q' - q_d'), derived
    here with sympy from the printed equations, at q = q' = 0 and t = 0 of pd_robot.yaml
    (q_d(0) = [0, 0.5], q_d'(0) = [1, 0])."""
    q1, q2, w1, w2, r1, r2 = sp.symbols("q1 q2 w1 w2 r1 r2")
    p1, p2, p3 = 3.473, 0.196, 0.242
    fd, fs, kp, kd = (5.3, 1.1), (8.45, 2.35), 20, 10
    M = sp.Matrix([[p1 + 2 * p3 * sp.cos(q2), p2 + p3 * sp.cos(q2)],
                   [p2 + p3 * sp.cos(q2), p2]])
    Vm = sp.Matrix([[-p3 * sp.sin(q2) * w2, -p3 * sp.sin(q2) * (w1 + w2)],
                    [p3 * sp.sin(q2) * w1, 0]])
    dq = sp.Matrix([w1, w2])
    u = -kp * (sp.Matrix([q1, q2]) - sp.Matrix([r1, r2])) - kd * (dq - sp.Matrix([1, 0]))
    rhs = u - Vm * dq - sp.diag(*fd) * dq - sp.Matrix([fs[0] * sp.tanh(w1), fs[1] * sp.tanh(w2)])
    f = sp.Matrix([w1, w2]).col_join(M.inv() * rhs)
    at = {q1: 0, q2: 0, w1: 0, w2: 0, r1: 0, r2: 0.5}
    A = np.array(f.jacobian([q1, q2, w1, w2]).subs(at), dtype=float)
    B = np.array(f.jacobian([r1, r2]).subs(at), dtype=float)
    return A, B


def test_pd_robot_at_its_initial_state_equals_the_analytic_jacobian():
    d = load_diagram(DIAGRAMS / "pd_robot.yaml")
    assert d.data["blocks"]["plant"]["params"]["q0"] == [0, 0]     # q = 0 at t = 0
    lin = linearize_diagram(d, ["ctrl.q_d"], ["plant.q"])
    A, B = robot_under_pd_jacobian()
    assert np.abs(lin.sys.A - A).max() < 1e-6 * np.abs(A).max()
    assert np.abs(lin.sys.B - B).max() < 1e-6 * np.abs(B).max()
    assert np.array_equal(lin.sys.C, np.hstack([np.eye(2), np.zeros((2, 2))]))
    got, want = np.sort_complex(lin.sys.poles()), np.sort_complex(np.linalg.eigvals(A))
    assert np.abs(got - want).max() < 1e-6
    assert np.allclose(lin.x, 0) and np.allclose(lin.u, [0, 0.5])


def test_at_a_later_time_linearises_about_the_state_reached():
    lin = linearize_diagram(DIAGRAMS / "pd_robot.yaml", ["plant.u"], ["plant.q"], at=0.5)
    assert lin.t == 0.5 and np.abs(lin.x).max() > 0.1               # the robot has moved
    # open loop: the torque input enters only through M(q)^-1
    assert np.abs(lin.sys.B[:2]).max() == 0 and np.abs(lin.sys.B[2:]).max() > 0.1


def estimators():
    return linearize_diagram(DIAGRAMS / "ch4_estimators_lti.yaml", ["meas.y[0]"],
                             ["xian.dxhat[0]", "high_gain.dxhat[0]", "filter.eta[0]"],
                             nonsmooth="drop")


def test_section_4_6_estimators_as_linear_systems():
    lin = estimators()
    s = control.tf("s")
    K0, K2 = 10, 10
    l1, l2 = 0.6 / 0.01, 25 / 0.015
    k, a = 7, 7
    K = k + a
    xian = s * (K0 * s + K2) / (s ** 2 + K0 * s + K2)           # [1] without its sgn term
    high_gain = l2 * s / (s ** 2 + l1 * s + l2)
    filt = control.ss([[-(k + 2 * a), -1], [1, -a]], [[K * K + 1], [-K]], [[1, 0]], [[-K]])
    w = np.logspace(-1, 3.5, 50)
    H = lin.sys(1j * w)
    for i, ref in enumerate((xian, high_gain, filt)):
        r = np.squeeze(ref(1j * w))
        assert np.abs(H[i, 0] - r).max() < 1e-10 * np.abs(r).max(), i   # measured <= 6.4e-13
    assert any("xian" in n and "jumps at the operating point left out" in n for n in lin.notes)


def test_central_difference_in_discrete_time():
    """After its start-up samples (at t = 0 it outputs 0 whatever the input), the delayed
    central difference is (1 - z^-2) / (2 T)."""
    lin = linearize_diagram(DIAGRAMS / "ch4_estimators_lti.yaml", ["meas.y[0]"], ["cd.y[0]"],
                            dt=1e-3, at=0.01, nonsmooth="drop")
    z = np.exp(1j * np.logspace(-1, np.log10(np.pi / 1e-3), 30) * 1e-3)
    want = (1 - z ** -2) / 2e-3                                   # (u_k - u_{k-2}) / (2 T)
    assert np.abs(np.squeeze(lin.sys(z)) - want).max() < 1e-9 * np.abs(want).max()
    start = linearize(DIAGRAMS / "ch4_estimators_lti.yaml", ["meas.y[0]"], ["cd.y[0]"],
                      dt=1e-3, nonsmooth="drop")
    assert np.abs(np.squeeze(start(z))).max() < 1e-6 * np.abs(want).max()


def test_sampled_data_loop_equals_zoh_discretisation():
    dt = 0.05
    d = loop({"type": "state_space", "params": {"A": A_P, "B": B_P, "C": C_P}},
             {"type": "transfer_function", "params": {"tf": "2*(z - 0.5)/(z - 0.2)", "dt": dt}})
    with pytest.raises(LinearizationError, match=r"block 'K' \(transfer_function\) is sampled "
                                                 r"\(period 0.05 s\) and lies in the loop; "
                                                 r"linearise in discrete time at its period "
                                                 r"\(--dt 0.05\)"):
        linearize(d, ["e.in1"], ["P.y"])
    # opened at the controller's output, the loop left holds no sampled block
    open_loop = linearize(d, ["K.y"], ["P.y"])
    w = np.logspace(-1, 2, 20)
    assert np.abs(open_loop(1j * w) + control.ss(A_P, B_P, C_P, 0)(1j * w)).max() < 1e-12
    sys = linearize(d, ["e.in1"], ["P.y"], dt=dt)
    Pd = control.sample_system(control.ss(A_P, B_P, C_P, 0), dt, method="zoh")
    want = control.feedback(Pd, control.tf([2, -1], [1, -0.2], dt))
    z = np.exp(1j * np.linspace(0.01, np.pi, 25))
    assert sys.dt == dt
    assert np.abs(sys(z) - want(z)).max() < 1e-9
    assert np.allclose(np.sort_complex(sys.poles()), np.sort_complex(want.poles()), atol=1e-9)


def test_opening_an_output_replaces_it_for_every_reader():
    d = loop({"type": "state_space", "params": {"A": A_P, "B": B_P, "C": C_P}},
             {"type": "gain", "params": {"k": 5}})
    sys = linearize(d, ["P.y"], ["K.y", "e.y"])          # the loop cut at P's output
    assert np.allclose(sys.D, [[5], [-5]]) and np.allclose(sys.C, 0)


def test_reference_and_timing_errors_are_one_line_and_name_where():
    f = str(DIAGRAMS / "pd_robot.yaml")
    cases = [
        (dict(inputs=["plant.uu"], outputs=["plant.q"]),
         f"{f}: --inputs 'plant.uu': block 'plant' has no port 'uu' (inputs: u, tau_d; "
         "outputs: x, q, dq)"),
        (dict(inputs=["robot.u"], outputs=["plant.q"]),
         f"{f}: --inputs 'robot.u': unknown block 'robot' (blocks: ref, plant, ctrl)"),
        (dict(inputs=["plant.u[2]"], outputs=["plant.q"]),
         f"{f}: --inputs 'plant.u[2]': plant.u has 2 elements, index 2 is out of range"),
        (dict(inputs=["plant.u"], outputs=["plant.q"], at=20.0),
         f"{f}: --at 20 s is past simulation.stop_time 10 s (raise it with --set "
         "simulation.stop_time=20)"),
        (dict(inputs=["plant.u"], outputs=["plant.q"], at=0.0005),
         f"{f}: --at 0.0005 s is not on the simulation grid (start_time 0 s + whole steps "
         "of 0.001 s)"),
        (dict(inputs=["plant.u[0]", "plant.u"], outputs=["plant.q"]),
         f"{f}: --inputs lists plant.u[0] twice"),
    ]
    for kw, msg in cases:
        with pytest.raises(LinearizationError) as err:
            linearize(f, **kw)
        assert str(err.value) == msg


def test_linearised_central_difference_predicts_its_noise_floor_in_the_ch4_run(shared_run):
    """The spectrum of the central difference in ch4_observer.yaml (white position noise of
    sigma = sqrt(0.125) 1e-3 rad at 1 kHz) sits on |H(e^{j w T})| 2 sigma / sqrt(N) of its
    discrete-time linearisation (the noise dominates it between 150 and 450 Hz)."""
    from fmuloop.runner.results.plots import amplitude_spectrum

    res = shared_run(DIAGRAMS / "ch4_observer.yaml", ["simulation.stop_time=3"])
    w = res.t >= 1.0 - 1e-9
    f, amp = amplitude_spectrum(res.t[w], res.signals["cd.y"][w, 0])
    band = (f > 150) & (f < 450)
    H = linearize(DIAGRAMS / "ch4_estimators_lti.yaml", ["meas.y[0]"], ["cd.y[0]"], dt=1e-3,
                  at=0.01, nonsmooth="drop")
    sigma = np.sqrt(0.125) * 10 ** (-60 / 20)
    pred = np.abs(np.squeeze(H(np.exp(2j * np.pi * f[band] * 1e-3)))) * 2 * sigma / np.sqrt(w.sum())
    ratio = np.sqrt(np.mean(amp[band, 0] ** 2)) / np.sqrt(np.mean(pred ** 2))
    assert 0.9 < ratio < 1.1, ratio        # measured 0.980 (3 s), 0.997 (10 s run)


def test_algebraic_loop_is_linearised_by_a_dense_solve():
    """p: x' = -x + v, y = x + 2 v, in the loop v = e.in1 - 4 y: y = (x + 2 e.in1) / 9."""
    d = loop({"type": "state_space", "params": {"A": [[-1]], "B": [[1]], "C": [[1]],
                                                "D": [[2]]}},
             {"type": "gain", "params": {"k": 4}})
    lin = linearize_diagram(d, ["e.in1"], ["P.y"])
    np.testing.assert_allclose([lin.sys.A[0, 0], lin.sys.B[0, 0], lin.sys.C[0, 0],
                                lin.sys.D[0, 0]], [-13 / 9, 1 / 9, 1 / 9, 2 / 9], rtol=1e-12)
