# Chapter 6, section 6.6 simulation: output feedback of the two-link robot (6-52) through a
# time-varying input delay: DNN observer (6-10)/(6-11) with the filter (5-7), predictor-PD
# controller (6-22) with the predictor integral e_z (6-7); Tables 6-1, 6-2 and Figure 6-1.
#   fmuloop run diagrams/ch6_delay.yaml                        # the 2 sin(t/10) + 10 ms case
#   fmuloop sweep diagrams/ch6_delay.yaml diagrams/ch6_table6_1.yaml
#   fmuloop sweep diagrams/ch6_delay.yaml diagrams/ch6_table6_2.yaml
#   fmuloop run diagrams/ch6_fig6_1.yaml                       # Figure 6-1 (+10 % / +10 %)
#
# GAINS. Section 6.6 gives B, the trajectory, tau_d and the delays, but no k, alpha, Gamma,
# neurons or run length. Those below were chosen by
#   fmuloop tune diagrams/ch6_delay.yaml diagrams/ch6_tune.yaml --out results/ch6-tune
# on the 2 sin(t/10) + 10 ms row of Table 6-1 ONLY (this file's delay): the objective is the
# RMS relative distance of its four cells (RMS tracking 0.2278 / 0.3024 deg, RMS estimation
# 0.0491 / 0.2050 deg/s) to the paper's. 168 evaluations: differential evolution (48: three
# generations of 16 over the 8-dimensional box of ch6_tune.yaml, seed 1) then Nelder-Mead (120,
# from the best; run as 60, then resumed from history.csv with the budget raised to 120).
# Best objective 0.132 (link 1 within 1 %, link 2 tracking +14 %, estimation -22 %); values
# rounded to 4 digits here. The other rows of Tables 6-1 and 6-2 use these gains untouched.
# (ch6_delay_fit_all.yaml extends this file with the gains tuned on all four rows at once,
# ch6_tune_all.yaml.)
#   k = [248.5, 24.79], alpha = [6.090, 15.11] (per joint, the same in filter, observer and
#   controller), Gamma_w = 0.5958, Gamma_v = 0.5823, L = 12 neurons, run length 20 s.
# Not tuned: w_init U[-1, 1] (as Chapter 4's observer); proj_bound 10 (the weight matrices'
# norms stay below 5, so the projection is inactive and the objective does not depend on it);
# x(0) = xhat(0) = 0 (6.6); seed 1.
# rk4 at 1 ms (1 kHz); RMS over the whole run [0, 20] s, per link, in deg and deg/s.
simulation: {stop_time: 20, step: 1.0e-3, solver: rk4, seed: 1, log_interval: 1}

blocks:
  ref:
    type: trajectory
    params:
      q: ["deg(40)*sin(1.5*t)*(1 - exp(-0.01*t**3))", "deg(20)*sin(1.5*t)*(1 - exp(-0.01*t**3))"]
  # tau_d of 6.6, into the robot's disturbance input (it enters (6-52) on the left)
  dist: {type: expression, params: {expr: ["0.2*sin(t/2)", "0.1*sin(t/4)"]}}
  # (6-52): no static friction in Chapter 6; x(0) = x'(0) = 0
  plant: {type: two_link_robot, params: {fs: [0, 0], q0: [0, 0], dq0: [0, 0]}}
  # the delay the plant sees (Table 6-2 varies only this one) and the controller's delay
  # (e_z (6-7) and the observer's u_tau): two expressions, equal here
  plant_delay: {type: delay_line, params: {n: 2, tau_ms: "2*sin(t/10) + 10"}}
  pred: {type: predictor_integral, params: {n: 2, tau_ms: "2*sin(t/10) + 10"}}
  # e = x - x_d (6-4) for the filter (5-7)
  err: {type: sum, params: {signs: "+-", n: 2}}
  filter: {type: ofb_filter, params: {k: [248.5, 24.79], alpha: [6.090, 15.11]}}
  # (6-10)/(6-11): B u_tau with u_tau delayed by the controller's delay (pred.u_tau)
  dnn:
    type: delay_dnn_observer
    params:
      B: inv([[3.5, 0.2], [0.2, 0.2]])
      k: [248.5, 24.79]
      alpha: [6.090, 15.11]
      L: 12
      gamma_w: 0.5958
      gamma_v: 0.5823
      w_init: [-1, 1]
      proj_bound: 10
  # (6-22) with ehat' = xhat' - x_d' and the best guess B of 6.6, solved for u in closed form
  ctrl:
    type: predictor_pd_controller
    params: {B: "inv([[3.5, 0.2], [0.2, 0.2]])", k: [248.5, 24.79], alpha: [6.090, 15.11]}

connections:
  - ref.q -> ctrl.q_d
  - ref.dq -> ctrl.dq_d
  - dnn.xhat1 -> ctrl.xhat
  - dnn.dxhat -> ctrl.dxhat
  - pred.ez_past -> ctrl.ez_past
  - pred.ez_weight -> ctrl.ez_weight
  - ctrl.u -> pred.u
  - ctrl.u -> plant_delay.u
  - plant_delay.u_tau -> plant.u
  - dist.y -> plant.tau_d
  - plant.q -> dnn.y
  - pred.u_tau -> dnn.u_tau
  - dnn.xtilde -> filter.xtilde
  - plant.q -> err.in1
  - ref.q -> err.in2
  - err.y -> filter.e
  - filter.eta -> dnn.eta

log: [plant.q, plant.dq, ref.q, dnn.xhat1, dnn.dxhat, ctrl.u, plant_delay.u_tau, ctrl.ez, plant_delay.tau,
      pred.tau, dist.y, plant.tau_d]

metrics:
  # Tables 6-1, 6-2: RMS over the run, per link, rad -> deg
  rms_tracking: {kind: rms, signal: plant.q, reference: ref.q, scale: 57.29577951308232}
  rms_estimation: {kind: rms, signal: dnn.dxhat, reference: plant.dq, scale: 57.29577951308232}
  # ||[W, V](T) - [W, V](0)||: how far the network moved (projection bound: 10 per matrix)
  drift.weights: {kind: drift_norm, signal: dnn.weights}

plots:
  - file: fig6_1.png
    title: "Delays, tracking and estimation errors, torques (cf. Fig. 6-1)"
    panels:
      - {signals: ["plant_delay.tau[0]", "pred.tau[0]"], ylabel: "delay (ms)", labels: [plant, controller]}
      - {signals: ["plant.q[0]", "plant.q[1]"], reference: ["ref.q[0]", "ref.q[1]"], scale: 57.29577951308232, ylabel: "tracking error (deg)", labels: [link 1, link 2]}
      - {signals: ["dnn.dxhat[0]", "dnn.dxhat[1]"], reference: ["plant.dq[0]", "plant.dq[1]"], scale: 57.29577951308232, ylabel: "estimation error (deg/s)", labels: [link 1, link 2]}
      - {signals: ["ctrl.u[0]", "ctrl.u[1]"], ylabel: "torque (N m)", labels: [link 1, link 2]}
