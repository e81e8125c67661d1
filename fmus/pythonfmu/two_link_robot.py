"""The two-link robot as a PythonFMU co-simulation slave (an FMU "exported by another tool").

Build it with ``fmuloop.fmus.build.build_pythonfmu()`` (runs ``pythonfmu build -f <this file>``);
the FMU is ``two_link_robot_pythonfmu.fmu`` (FMI 2.0, CoSimulation only, needs a Python with
pythonfmu at run time, as every PythonFMU export does).

Equations: exactly those of ``fmuloop.blocks.plants.TwoLinkRobot.derivative`` (same order of
floating-point operations), M(q) q'' + Vm(q, q') q' + Fd q' + Fs tanh(q') + tau_d = tau.
doStep integrates with classical RK4 substeps, n = ceil(step / cs_max_step) equal substeps per
communication step (cs_max_step defaults to 1e-3 s), inputs held over the step.

This module must stay importable on its own (PythonFMU copies it into the FMU): standard
library and pythonfmu only.
"""
import math

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

_PARAMS = (("p1", 3.473, "kg.m2"), ("p2", 0.196, "kg.m2"), ("p3", 0.242, "kg.m2"),
           ("fd1", 5.3, "N.m.s"), ("fd2", 1.1, "N.m.s"), ("fs1", 0.0, "N.m"), ("fs2", 0.0, "N.m"))
_INITIAL = ("q1_0", "q2_0", "dq1_0", "dq2_0")
_INPUTS = ("tau1", "tau2", "td1", "td2")
_OUTPUTS = ("q1", "q2", "dq1", "dq2")


class TwoLinkRobotPythonFMU(Fmi2Slave):
    """Two-link revolute robot, FMI 2.0 co-simulation with internal fixed-step RK4."""

    author = "fmuloop"
    description = ("Two-link revolute robot (PythonFMU twin of the bundled C FMU); RK4 substeps "
                   "of at most cs_max_step, inputs held over the communication step")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "two_link_robot_pythonfmu"      # also the modelIdentifier / file name
        for name, value, _unit in _PARAMS:
            setattr(self, name, value)
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        for name in _INITIAL + ("cs_max_step",):
            setattr(self, name, 1e-3 if name == "cs_max_step" else 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        for name in _INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous))
        for name in _OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous))

    def exit_initialization_mode(self):
        self.q1, self.q2, self.dq1, self.dq2 = self.q1_0, self.q2_0, self.dq1_0, self.dq2_0

    def _f(self, q2, dq1, dq2):
        """(ddq1, ddq2): same operation order as TwoLinkRobot.derivative."""
        p1, p2, p3 = self.p1, self.p2, self.p3
        s2, c2 = math.sin(q2), math.cos(q2)
        m11, m12, m22 = p1 + 2.0 * p3 * c2, p2 + p3 * c2, p2
        r1 = (self.tau1 - self.td1 + p3 * s2 * dq2 * dq1 + p3 * s2 * (dq1 + dq2) * dq2
              - self.fd1 * dq1 - self.fs1 * math.tanh(dq1))
        r2 = (self.tau2 - self.td2 - p3 * s2 * dq1 * dq1
              - self.fd2 * dq2 - self.fs2 * math.tanh(dq2))
        det = m11 * m22 - m12 * m12
        return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det

    def do_step(self, current_time, step_size):
        if not self.cs_max_step > 0:
            self.log("cs_max_step must be > 0", Fmi2Status.error)
            return False
        n = max(1, math.ceil(step_size / self.cs_max_step - 1e-9))
        h = step_size / n
        x = [self.q1, self.q2, self.dq1, self.dq2]
        f = self._f
        for _ in range(n):
            q1, q2, v1, v2 = x
            a1, a2 = f(q2, v1, v2)
            k1 = (v1, v2, a1, a2)
            y = [x[i] + 0.5 * h * k1[i] for i in range(4)]
            a1, a2 = f(y[1], y[2], y[3])
            k2 = (y[2], y[3], a1, a2)
            y = [x[i] + 0.5 * h * k2[i] for i in range(4)]
            a1, a2 = f(y[1], y[2], y[3])
            k3 = (y[2], y[3], a1, a2)
            y = [x[i] + h * k3[i] for i in range(4)]
            a1, a2 = f(y[1], y[2], y[3])
            k4 = (y[2], y[3], a1, a2)
            x = [x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(4)]
        if not all(math.isfinite(v) for v in x):
            self.log(f"state not finite at t = {current_time + step_size}", Fmi2Status.error)
            return False
        self.q1, self.q2, self.dq1, self.dq2 = x
        return True
