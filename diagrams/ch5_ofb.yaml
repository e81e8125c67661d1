# Chapter 5, section 5.6 as a simulation of the testbed: the DNN observer (5-8)/(5-9) with the
# filter (5-7) and the OFB tracking controller (5-23) run the two-link robot (4-41) from the
# encoder position in a 1 kHz digital loop (4.6: 614400 counts/rev, QNX at 1 kHz).
#   fmuloop run diagrams/ch5_ofb.yaml                                     # proposed controller
#   fmuloop run diagrams/ch5_pid.yaml                                     # PID baseline
#   fmuloop sweep diagrams/ch5_ofb.yaml diagrams/ch5_table5_1.yaml        # Table 5-1
#   fmuloop sweep diagrams/ch5_ofb.yaml diagrams/ch5_table5_1_link2.yaml  # + link 2 without friction
#   fmuloop sweep diagrams/ch5_ofb.yaml diagrams/ch5_network.yaml         # what the DNN adds
#   fmuloop run diagrams/ch5_ofb.yaml --set blocks.dnn.params.adapt=false # frozen network
description: >
  DNN observer-based output-feedback tracking (5-7), (5-8), (5-9), (5-23) of the two-link robot
  from quantised encoder positions in a 1 kHz sampled loop with a zero-order hold on the torque.
# Run length and windows: 5.6 gives neither. The link-1 trajectory reaches its full amplitude
# at ~10 s (1 - exp(-0.01 t^3) = 0.99995 at t = 10 s), so the steady state is taken as
# [10, 20] s of a 20 s run (10 s = 2.4 periods of x_d1, 3.2 of x_d2). rk4 at 1 ms: the sampled
# blocks (encoder, backward difference, hold) run at 1 kHz; the observer and filter integrate
# between samples with the encoder reading and the torque held, which is the observer's
# discretisation in the real-time loop. seed 1: the uniform initial weights.
simulation: {stop_time: 20, step: 1.0e-3, solver: rk4, seed: 1, log_interval: 1}

# Values several blocks share, written once (used as $name): the gains k, alpha of 5.6 of the
# filter (5-7) that the observer (5-8) and the controller (5-23) repeat (the compile step
# refuses a mismatch), the hidden layer the controller evaluates, and the nominal inertia
# parameters of G = M^-1 (Assumption 5.2) that the observer and the controller both use:
# `--set parameters.p1=3.0` makes the model wrong in both.
parameters:
  k: "diag(25, 90)"
  alpha: "diag(22, 30)"
  L: 7
  p1: 3.473
  p2: 0.196
  p3: 0.242

blocks:
  # 5.6 (in degrees): x_d1 = 30 sin(1.5 t)(1 - exp(-0.01 t^3)), x_d2 = 30 sin(2 t)(1 - exp(-0.05 t^3))
  ref:
    type: trajectory
    params:
      q: ["deg(30)*sin(1.5*t)*(1 - exp(-0.01*t**3))", "deg(30)*sin(2*t)*(1 - exp(-0.05*t**3))"]
  # (4-41)/(4-42) with 4.6's best-guess parameters and static friction; x(0) = x'(0) = 0 (5.6).
  plant:
    type: two_link_robot
    params: {p1: 3.473, p2: 0.196, p3: 0.242, fd: [5.3, 1.1], fs: [8.45, 2.35], q0: [0, 0], dq0: [0, 0]}
  # The encoder: 614400 counts/rev (D = 1.02e-5 rad = 5.9e-4 deg), sampled at 1 kHz. Everything
  # the controllers and the observer see of the robot is this reading.
  enc: {type: encoder, params: {counts: 614400, rounding: floor}}
  # Backward difference of the encoder reading: the PID's velocity (ch5_pid.yaml) and the
  # comparison of Fig. 5-3 here.
  bd: {type: backward_difference}
  # Filter (5-7): inputs xtilde (from the observer) and e = x - x_d; k, alpha of 5.6.
  filter: {type: ofb_filter, params: {k: $k, alpha: $alpha}}
  # DNN observer (5-8)/(5-9), gains of 5.6: 7 hidden neurons, Gamma_w = 0.2 I_8,
  # Gamma_v1 = Gamma_v2 = 0.2 I_2, beta1 = 0.2, weights U[0.1, 0.3], xhat(0) = xhat'(0) = 0.
  # G = M^-1 from the nominal p1, p2, p3 (Assumption 5.2); proj_bound 10: the initial
  # matrices have norms ~0.8 (W) and ~1.1 (V).
  dnn:
    type: dnn_ofb_observer
    params:
      L: $L
      k: $k
      alpha: $alpha
      beta1: 0.2
      gamma_w: 0.2*eye(8)
      gamma_v1: 0.2*eye(2)
      gamma_v2: 0.2*eye(2)
      w_init: [0.1, 0.3]
      proj_bound: 10
      adapt: true
      p1: $p1
      p2: $p2
      p3: $p3
  # OFB controller (5-23) with ehat' (see (5-24)); beta2 = 0.2, G^-1 = M(x) nominal.
  ctrl:
    type: ofb_controller
    params: {k: $k, alpha: $alpha, beta2: 0.2, L: $L, p1: $p1, p2: $p2, p3: $p3}
  # The 1 kHz digital loop: the torque computed at t_k is held until t_k + 1 ms.
  zoh: {type: zero_order_hold, params: {n: 2}}

connections:
  - plant.q -> enc.x
  - enc.y -> bd.u
  # observer and filter
  - enc.y -> dnn.y
  - zoh.y -> dnn.u
  - ref.q -> dnn.x_d
  - ref.dq -> dnn.dx_d
  - dnn.xtilde -> filter.xtilde
  - dnn.e -> filter.e
  - filter.eta -> dnn.eta
  - filter.xtilde_f -> dnn.xtilde_f
  # controller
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

log: [ref.q, plant.q, plant.dq, enc.y, zoh.y, dnn.dxhat, dnn.xhat1, bd.y]

metrics:
  # Table 5-1: steady-state RMS tracking error (deg) and torque (N m), per link. The error is
  # the true one (plant.q); the encoder's reading differs from it by less than D = 5.9e-4 deg.
  # The torque is the held torque the robot receives.
  ss_rms_error: {kind: rms, signal: plant.q, reference: ref.q, window: [10, 20], scale: 57.29577951308232}
  ss_rms_torque: {kind: rms, signal: zoh.y, window: [10, 20]}
  max_error: {kind: max_abs, signal: plant.q, reference: ref.q, window: [10, 20], scale: 57.29577951308232}
  # The observer: steady-state velocity estimation error (rad/s) and that of the backward
  # difference of the encoder (Fig. 5-3), and the position estimation error (rad).
  ss_rms_velocity_error.dnn: {kind: rms, signal: dnn.dxhat, reference: plant.dq, window: [10, 20]}
  ss_rms_velocity_error.backward_difference: {kind: rms, signal: bd.y, reference: plant.dq, window: [10, 20]}
  ss_rms_position_error.dnn: {kind: rms, signal: dnn.xhat1, reference: plant.q, window: [10, 20]}
  # ||W(T) - W(0)|| of the network (weights = [W 16, V 28]).
  drift.weights: {kind: drift_norm, signal: dnn.weights}
  drift.W: {kind: drift_norm, signal: "dnn.weights[0:16]"}
  drift.V: {kind: drift_norm, signal: "dnn.weights[16:44]"}

plots:
  - file: fig5_1_tracking_errors.png
    title: "Tracking errors e(t) (cf. Fig. 5-1): (a) link 1, (b) link 2"
    panels:
      - {signals: ["plant.q[0]"], reference: ["ref.q[0]"], scale: 57.29577951308232, ylabel: "(a) e1 (deg)"}
      - {signals: ["plant.q[1]"], reference: ["ref.q[1]"], scale: 57.29577951308232, ylabel: "(b) e2 (deg)"}
  - file: fig5_2_torques.png
    title: "Control torques (cf. Fig. 5-2)"
    panels:
      - {signals: ["zoh.y[0]"], ylabel: "u1 (N m)"}
      - {signals: ["zoh.y[1]"], ylabel: "u2 (N m)"}
  - file: fig5_3_velocity_estimates.png
    title: "Velocity: (a) DNN observer, (b) backward difference, and their amplitude spectra (cf. Fig. 5-3)"
    panels:
      - {signals: ["dnn.dxhat[0]", "dnn.dxhat[1]"], ylabel: "(a) DNN (rad/s)", labels: [link 1, link 2]}
      - {signals: ["bd.y[0]", "bd.y[1]"], ylabel: "(b) backward diff. (rad/s)", labels: [link 1, link 2]}
      - {kind: spectrum, signals: ["dnn.dxhat[0]", "dnn.dxhat[1]"], window: [10, 20], ylabel: "|X(f)| DNN", labels: [link 1, link 2]}
      - {kind: spectrum, signals: ["bd.y[0]", "bd.y[1]"], window: [10, 20], ylabel: "|X(f)| backward diff.", labels: [link 1, link 2]}
