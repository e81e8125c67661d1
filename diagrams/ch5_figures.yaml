# Figures 5-1 and 5-2 with every controller in one picture: the proposed loop of ch5_ofb.yaml
# and the PID loop of ch5_pid.yaml side by side on two copies of the same robot, encoder and
# 1 kHz loop, in one run (the sweep runs them separately, for Table 5-1).
#   fmuloop run diagrams/ch5_figures.yaml
# Fig. 5-1's [1] (Xian et al.'s discontinuous OFB controller) is not reproduced (see docs/studies.md).
extends: ch5_ofb.yaml
description: >
  Proposed OFB controller and PID baseline, each on its own copy of the robot, for Figs. 5-1
  (tracking errors) and 5-2 (torques) of both controllers in one run.
blocks:
  # the PID loop (as in ch5_pid.yaml)
  plant_pid:
    type: two_link_robot
    params: {p1: 3.473, p2: 0.196, p3: 0.242, fd: [5.3, 1.1], fs: [8.45, 2.35], q0: [0, 0], dq0: [0, 0]}
  enc_pid: {type: encoder, params: {counts: 614400, rounding: floor}}
  bd_pid: {type: backward_difference}
  pid:
    type: pid_controller
    params: {kp: "diag(750, 90)", ki: "diag(650, 100)", kd: "diag(120, 30)"}
connections:
  # the proposed loop of ch5_ofb.yaml
  - plant.q -> enc.x
  - enc.y -> bd.u
  - enc.y -> dnn.y
  - zoh.y -> dnn.u
  - ref.q -> dnn.x_d
  - ref.dq -> dnn.dx_d
  - dnn.xtilde -> filter.xtilde
  - dnn.e -> filter.e
  - filter.eta -> dnn.eta
  - filter.xtilde_f -> dnn.xtilde_f
  - enc.y -> ctrl.y
  - ref.q -> ctrl.x_d
  - ref.dq -> ctrl.dx_d
  - ref.ddq -> ctrl.ddx_d
  - dnn.xhat -> ctrl.xhat
  - filter.xtilde_f -> ctrl.v
  - dnn.W_hat -> ctrl.W_hat
  - dnn.V_hat -> ctrl.V_hat
  - ctrl.u -> zoh.u
  - zoh.y -> plant.u
  # the PID loop (the PID holds its own output between samples)
  - plant_pid.q -> enc_pid.x
  - enc_pid.y -> bd_pid.u
  - enc_pid.y -> pid.q
  - bd_pid.y -> pid.dq
  - ref.q -> pid.q_d
  - ref.dq -> pid.dq_d
  - pid.u -> plant_pid.u

log: [ref.q, plant.q, plant.dq, zoh.y, dnn.dxhat, bd.y, plant_pid.q, pid.u]

metrics:
  pid.ss_rms_error: {kind: rms, signal: plant_pid.q, reference: ref.q, window: [10, 20], scale: 57.29577951308232}
  proposed.ss_rms_error: {kind: rms, signal: plant.q, reference: ref.q, window: [10, 20], scale: 57.29577951308232}
  pid.ss_rms_torque: {kind: rms, signal: pid.u, window: [10, 20]}
  proposed.ss_rms_torque: {kind: rms, signal: zoh.y, window: [10, 20]}

tables:
  - title: "Table 5-1 (steady state 10-20 s; link 1 / link 2)"
    rows: {PID: pid, proposed: proposed}
    columns: {"RMS error (deg)": ss_rms_error, "RMS torque (N m)": ss_rms_torque}

plots:
  - file: fig5_1_tracking_errors.png
    title: "Tracking errors e(t) of (a) link 1 and (b) link 2: PID and proposed (cf. Fig. 5-1)"
    panels:
      - {signals: ["plant_pid.q[0]", "plant.q[0]"], reference: ["ref.q[0]", "ref.q[0]"], scale: 57.29577951308232, ylabel: "(a) e1 (deg)", labels: [PID, proposed]}
      - {signals: ["plant_pid.q[1]", "plant.q[1]"], reference: ["ref.q[1]", "ref.q[1]"], scale: 57.29577951308232, ylabel: "(b) e2 (deg)", labels: [PID, proposed]}
  - file: fig5_2_torques.png
    title: "Control torques of links 1 and 2: (a), (b) PID; (e), (f) proposed (cf. Fig. 5-2)"
    panels:
      - {signals: ["pid.u[0]"], ylabel: "(a) PID u1 (N m)"}
      - {signals: ["pid.u[1]"], ylabel: "(b) PID u2 (N m)"}
      - {signals: ["zoh.y[0]"], ylabel: "(e) proposed u1 (N m)"}
      - {signals: ["zoh.y[1]"], ylabel: "(f) proposed u2 (N m)"}
  - file: fig5_3_velocity_estimates.png
    title: "Velocity: (a) DNN observer, (b) backward difference, and their amplitude spectra (cf. Fig. 5-3)"
    panels:
      - {signals: ["dnn.dxhat[0]", "dnn.dxhat[1]"], ylabel: "(a) DNN (rad/s)", labels: [link 1, link 2]}
      - {signals: ["bd.y[0]", "bd.y[1]"], ylabel: "(b) backward diff. (rad/s)", labels: [link 1, link 2]}
      - {kind: spectrum, signals: ["dnn.dxhat[0]", "dnn.dxhat[1]"], window: [10, 20], ylabel: "|X(f)| DNN", labels: [link 1, link 2]}
      - {kind: spectrum, signals: ["bd.y[0]", "bd.y[1]"], window: [10, 20], ylabel: "|X(f)| backward diff.", labels: [link 1, link 2]}
