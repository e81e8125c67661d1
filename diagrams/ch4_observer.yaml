# Chapter 4, section 4.6 simulation: four velocity estimators watch the same noisy position
# measurement of the same PD-controlled two-link robot; Table 4-1 and Figures 4-2, 4-3, 4-5.
#   fmuloop run diagrams/ch4_observer.yaml --out out/ch4
#   fmuloop run diagrams/ch4_observer.yaml --set blocks.noise.params.snr_db=50   # Table 4-1 caption
#   fmuloop run diagrams/ch4_observer.yaml --set blocks.dnn.params.adapt=false   # frozen network
description: >
  DNN observer (4-9), (4-12), (4-18) with the dynamic filter (4-6)-(4-8) against Xian et al. [1],
  the high-gain observer [2] and the central difference, on (4-41) with noisy positions.
# rk4 at 1 ms: the sampled blocks (noise, differences) run at the 1 kHz of 4.6 and the
# observers integrate between samples with the measurement held. Euler at 1 ms roughly doubles
# the steady-state error of [1] and of the DNN observer (their sgn terms and the 126 eta gain
# are integrated badly: 0.054/0.062 and 0.050/0.046 rad/s vs 0.034/0.039 and 0.029/0.030 with
# rk4 at 60 dB), so it would measure the integrator, not the observers. seed: repeatable noise
# and weights (each block draws from its own stream derived from seed and block name).
simulation: {stop_time: 10, step: 1.0e-3, solver: rk4, seed: 1, log_interval: 1}

# The gains k, alpha of the filter (4-6)-(4-8) that the DNN observer's (4-12) must repeat:
# written once, used as $k, $alpha by both blocks (the compile step refuses a mismatch), so
# `--set parameters.k=10` changes both.
parameters: {k: 7, alpha: 7}

blocks:
  # 4.6: x_d = [0.5 sin 2t, 0.5 cos 2t] (exact derivatives from the trajectory block)
  ref: {type: trajectory, params: {q: ["0.5*sin(2*t)", "0.5*cos(2*t)"]}}
  # (4-41)/(4-42) with the static friction of 4.6 (simulated as (4-41) itself, with M^-1 on
  # Fs; the printed f(x, x') drops it); x(0) = x'(0) = 0 as in 4.6.
  plant:
    type: two_link_robot
    params: {fs: [8.45, 2.35], q0: [0, 0], dq0: [0, 0]}
  # White Gaussian position noise at 1 kHz. SNR against signal_power = 0.5^2/2 = 0.125 rad^2,
  # the power of the nominal trajectory on each link. 60 dB as in the text of 4.6 (the Table
  # 4-1 caption says 50 dB: --set blocks.noise.params.snr_db=50).
  noise: {type: measurement_noise, params: {snr_db: 60, signal_power: 0.125}}
  # 4.6: "the angular velocity used only in the control law is determined numerically by a
  # standard backwards difference" of the (noisy) measured position.
  bd: {type: backward_difference}
  # PD of 4.6 with the stabilising sign u = -20 e - 10 e' (the text prints +20, +10).
  ctrl: {type: pd_controller, params: {kp: 20, kd: 10}}
  # The estimators (each reads only noise.y; the DNN also reads the input u):
  cd: {type: central_difference}                       # delayed central difference
  xian: {type: xian_observer, params: {K0: 10, K1: 6, K2: 10}}           # [1]; dxhat = p + K0 xt
  high_gain:                                                              # [2]; dxhat = z
    type: high_gain_observer
    params: {alpha1: 0.6, alpha2: 25, eps1: 0.01, eps2: 0.015}
  # Dynamic filter (4-6)-(4-8): k, alpha must equal the observer's. p(0) = (k + alpha) xtilde(0)
  # with xtilde(0) the observer's xtilde at t = 0: x(0) = xhat(0) = 0, so it is the noise of the
  # first sample (~4e-4 rad; 14x that in p(0)), not 0 (set xtilde0 to fix it).
  filter: {type: dynamic_filter, params: {k: $k, alpha: $alpha}}   # p(0) = (k+alpha) xtilde(0) from its input
  # DNN observer, 4.6 gains: k = alpha = 7, gamma = 8, beta1 = 6, Gamma_wf = Gamma_wg = 3 I_8,
  # Gamma_v = 3 I_2, 7 hidden neurons, weights U[-1, 1], xhat(0) = 0. proj_bound 10: the
  # initial matrices have norms 2.3-4 (at most sqrt(28) = 5.3 for U[-1, 1]); with this bound
  # the projection is never active in this study (weights drift by < 1).
  dnn:
    type: dnn_observer
    params:
      k: $k
      alpha: $alpha
      gamma: 8
      beta1: 6
      L_f: 7
      L_g: 7
      gamma_wf: 3*eye(8)
      gamma_wg: 3*eye(8)
      gamma_vf: 3*eye(2)
      gamma_vg: 3*eye(2)
      w_init: [-1, 1]
      proj_bound: 10
      adapt: true

connections:
  - ref.q -> ctrl.q_d
  - ref.dq -> ctrl.dq_d
  - plant.q -> noise.x
  - noise.y -> ctrl.q
  - noise.y -> bd.u
  - bd.y -> ctrl.dq
  - ctrl.u -> plant.u
  - noise.y -> cd.u
  - noise.y -> xian.y
  - noise.y -> high_gain.y
  - noise.y -> dnn.y
  - ctrl.u -> dnn.u
  - dnn.xtilde -> filter.xtilde
  - filter.eta -> dnn.eta
  - filter.xtilde_f -> dnn.xtilde_f

log: [plant.q, plant.dq, noise.y, ctrl.u, bd.y, cd.y, xian.dxhat, high_gain.dxhat, dnn.dxhat,
      dnn.xhat1]

metrics:
  # Table 4-1: RMS velocity estimation error (rad/s, per link), transient 0-1 s, steady 1-10 s.
  # Every estimate is compared with the true velocity at the same sample time t_k (for the
  # central difference this includes its one-sample lag: it is what a user gets at t_k).
  rms_transient.central_difference: {kind: rms, signal: cd.y, reference: plant.dq, window: [0, 1]}
  rms_transient.xian: {kind: rms, signal: xian.dxhat, reference: plant.dq, window: [0, 1]}
  rms_transient.high_gain: {kind: rms, signal: high_gain.dxhat, reference: plant.dq, window: [0, 1]}
  rms_transient.dnn: {kind: rms, signal: dnn.dxhat, reference: plant.dq, window: [0, 1]}
  rms_steady.central_difference: {kind: rms, signal: cd.y, reference: plant.dq, window: [1, 10]}
  rms_steady.xian: {kind: rms, signal: xian.dxhat, reference: plant.dq, window: [1, 10]}
  rms_steady.high_gain: {kind: rms, signal: high_gain.dxhat, reference: plant.dq, window: [1, 10]}
  rms_steady.dnn: {kind: rms, signal: dnn.dxhat, reference: plant.dq, window: [1, 10]}
  # Table 4-1's cells are one number per method: the RMS of the Euclidean norm of the vector
  # error, sqrt(mean ||xhat' - x'||^2) over the window (the text defines no per-link split;
  # the per-link numbers above stay for comparison: norm = hypot of the two per-link RMS).
  rms_transient_norm.central_difference: {kind: rms_norm, signal: cd.y, reference: plant.dq, window: [0, 1]}
  rms_transient_norm.xian: {kind: rms_norm, signal: xian.dxhat, reference: plant.dq, window: [0, 1]}
  rms_transient_norm.high_gain: {kind: rms_norm, signal: high_gain.dxhat, reference: plant.dq, window: [0, 1]}
  rms_transient_norm.dnn: {kind: rms_norm, signal: dnn.dxhat, reference: plant.dq, window: [0, 1]}
  rms_steady_norm.central_difference: {kind: rms_norm, signal: cd.y, reference: plant.dq, window: [1, 10]}
  rms_steady_norm.xian: {kind: rms_norm, signal: xian.dxhat, reference: plant.dq, window: [1, 10]}
  rms_steady_norm.high_gain: {kind: rms_norm, signal: high_gain.dxhat, reference: plant.dq, window: [1, 10]}
  rms_steady_norm.dnn: {kind: rms_norm, signal: dnn.dxhat, reference: plant.dq, window: [1, 10]}
  # the backward difference the PD uses, for comparison (not in Table 4-1)
  rms_steady.backward_difference: {kind: rms, signal: bd.y, reference: plant.dq, window: [1, 10]}
  # DNN position estimation error (4.6 tunes all observers to a similar position error)
  rms_position_steady.dnn: {kind: rms, signal: dnn.xhat1, reference: plant.q, window: [1, 10]}
  # ||W(T) - W(0)||: all weights, and per matrix (weights = [W_f 16, V_f 28, W_g 32, V_g 56])
  drift.weights: {kind: drift_norm, signal: dnn.weights}
  drift.W_f: {kind: drift_norm, signal: "dnn.weights[0:16]"}
  drift.V_f: {kind: drift_norm, signal: "dnn.weights[16:44]"}
  drift.W_g: {kind: drift_norm, signal: "dnn.weights[44:76]"}
  drift.V_g: {kind: drift_norm, signal: "dnn.weights[76:132]"}

tables:
  - title: "Table 4-1: RMS velocity estimation error (rad/s; link 1, link 2)"
    rows: {transient (0-1 s): rms_transient, steady state (1-10 s): rms_steady}
    columns: {central difference: central_difference, "[1]": xian, "[2]": high_gain,
              proposed: dnn}
  # The same with one number per cell (RMS of the error norm), beside the dissertation's
  # (Table 4-1 printed for 50 dB in its caption, 60 dB in the text of 4.6).
  - title: "Table 4-1: RMS of the velocity estimation error norm (rad/s), beside the dissertation's"
    rows: {transient (0-1 s): rms_transient_norm, steady state (1-10 s): rms_steady_norm}
    columns: {central difference: central_difference, "[1]": xian, "[2]": high_gain,
              proposed: dnn}
    reference:
      transient (0-1 s): [66.2682, 0.1780, 0.1040, 0.1309]
      steady state (1-10 s): [8.1608, 0.0565, 0.0538, 0.0504]

plots:
  - file: fig4_2_velocity_estimates.png
    title: "Velocity estimates (cf. Fig. 4-2): (a) [1], (b) [2], (c) proposed, (d) central difference"
    panels:
      - {signals: ["xian.dxhat[0]", "xian.dxhat[1]"], ylabel: "[1] (rad/s)", labels: [link 1, link 2]}
      - {signals: ["high_gain.dxhat[0]", "high_gain.dxhat[1]"], ylabel: "[2] (rad/s)", labels: [link 1, link 2]}
      - {signals: ["dnn.dxhat[0]", "dnn.dxhat[1]"], ylabel: "proposed (rad/s)", labels: [link 1, link 2]}
      - {signals: ["cd.y[0]", "cd.y[1]"], ylabel: "central diff. (rad/s)", labels: [link 1, link 2]}
  - file: fig4_3_steady_state_estimates.png
    title: "Steady-state velocity estimates (cf. Fig. 4-3)"
    panels:
      - {signals: ["xian.dxhat[0]", "xian.dxhat[1]"], window: [8, 10], ylabel: "[1] (rad/s)"}
      - {signals: ["high_gain.dxhat[0]", "high_gain.dxhat[1]"], window: [8, 10], ylabel: "[2] (rad/s)"}
      - {signals: ["dnn.dxhat[0]", "dnn.dxhat[1]"], window: [8, 10], ylabel: "proposed (rad/s)"}
      - {signals: ["cd.y[0]", "cd.y[1]"], window: [8, 10], ylabel: "central diff. (rad/s)"}
  - file: fig4_5_errors_and_spectra.png
    title: "Steady-state velocity estimation errors (a)-(d) and spectra of the estimates (e)-(h) (cf. Fig. 4-5)"
    panels:
      - {signals: ["xian.dxhat[0]", "xian.dxhat[1]"], reference: ["plant.dq[0]", "plant.dq[1]"], window: [1, 10], ylabel: "(a) [1] error (rad/s)"}
      - {signals: ["high_gain.dxhat[0]", "high_gain.dxhat[1]"], reference: ["plant.dq[0]", "plant.dq[1]"], window: [1, 10], ylabel: "(b) [2] error (rad/s)"}
      - {signals: ["dnn.dxhat[0]", "dnn.dxhat[1]"], reference: ["plant.dq[0]", "plant.dq[1]"], window: [1, 10], ylabel: "(c) proposed error (rad/s)"}
      - {signals: ["cd.y[0]", "cd.y[1]"], reference: ["plant.dq[0]", "plant.dq[1]"], window: [1, 10], ylabel: "(d) central diff. error (rad/s)"}
      - {kind: spectrum, signals: ["xian.dxhat[0]", "xian.dxhat[1]"], window: [1, 10], ylabel: "(e) |X(f)| [1]"}
      - {kind: spectrum, signals: ["high_gain.dxhat[0]", "high_gain.dxhat[1]"], window: [1, 10], ylabel: "(f) |X(f)| [2]"}
      - {kind: spectrum, signals: ["dnn.dxhat[0]", "dnn.dxhat[1]"], window: [1, 10], ylabel: "(g) |X(f)| proposed"}
      - {kind: spectrum, signals: ["cd.y[0]", "cd.y[1]"], window: [1, 10], ylabel: "(h) |X(f)| central diff."}
