# Figure 3-2 with the plant swapped for the two-link robot FMU (built from fmus/src by
# `fmuloop fmu build two_link_robot`; FMI 2.0, model exchange and co-simulation in one file).
# Everything else - trajectory, DNN identifier, RISE controller, metrics, plots - comes from
# ch3_identifier_rise.yaml unchanged: only the plant block is replaced.
#
#   fmuloop run diagrams/ch3_identifier_rise_fmu.yaml                          # ME: states join the ODE
#   fmuloop run diagrams/ch3_identifier_rise_fmu.yaml --set blocks.plant.kind=cs  # CS: doStep every 1 ms
#   ... --set blocks.plant.kind=cs --set simulation.coupling=iterative --set blocks.plant.interpolate_inputs=true
#       (each step iterated from the saved FMU state, inputs interpolated: 5e-5 rad from ME over 3 s)
#   ... --set blocks.plant.path=../build/fmus/two_link_robot_fmi3.fmu --set blocks.plant.kind=cs \
#       --set simulation.coupling=iterative --set blocks.plant.interpolate_inputs=true \
#       --set simulation.coupling_order=3
#       (the cubic through the past communication points: 5.5e-7 rad from ME over 3 s, 4.5e-5 over 8 s)
#   ... --set blocks.plant.path=../build/fmus/two_link_robot_fmi3.fmu           # FMI 3.0
#   ... --set blocks.plant.path=../build/fmus/two_link_robot_pythonfmu.fmu --set blocks.plant.kind=cs
#       (the same robot exported by PythonFMU: `fmuloop fmu build pythonfmu`)
extends: ch3_identifier_rise.yaml
blocks:
  plant:
    type: fmu
    path: ../build/fmus/two_link_robot.fmu     # relative to this file
    kind: me                                   # me | cs
    inputs:  {u: [tau1, tau2]}
    outputs: {x: [q1, q2, dq1, dq2], q: [q1, q2]}
    start:   {q1_0: -0.3, q2_0: 0.2, dq1_0: 0, dq2_0: 0}   # q0 = [-0.3, 0.2], q0' = 0 (section 3.5)
