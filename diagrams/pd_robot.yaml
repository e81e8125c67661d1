# Two-link robot (3-43) with the static friction of chapters 4-5 under a joint-space PD law on
# the TRUE velocity: the engine benchmark and a known-answer test against scipy DOP853
# (tests/known_answer/test_pd_robot.py, bench/bench_engine.py).
#   plant: p1..p3, Fd = diag(5.3, 1.1) at their defaults; Fs = diag(8.45, 2.35) tanh(q');
#          no disturbance (tau_d left unconnected reads zero); q(0) = q'(0) = 0 (defaults).
#   ctrl:  u = -20 (q - q_d) - 10 (q' - q_d') (the stabilising sign, see PDController).
#   ref:   q_d = [0.5 sin 2t, 0.5 cos 2t] (so e(0) = [0, -0.5]: a step at t = 0).
simulation: {stop_time: 10, step: 1.0e-3, solver: rk4, seed: 1, log_interval: 1}
blocks:
  ref:   {type: trajectory, params: {q: ["0.5*sin(2*t)", "0.5*cos(2*t)"]}}
  plant: {type: two_link_robot, params: {fs: [8.45, 2.35], q0: [0, 0], dq0: [0, 0]}}
  ctrl:  {type: pd_controller, params: {kp: 20, kd: 10}}
connections:
  - ref.q -> ctrl.q_d
  - ref.dq -> ctrl.dq_d
  - plant.q -> ctrl.q
  - plant.dq -> ctrl.dq         # true velocity (no numerical differentiation here)
  - ctrl.u -> plant.u
log: [plant.x, ref.q, ctrl.u]
metrics:
  q_final: {kind: final, signal: plant.q}
  rms_tracking_1_10s: {kind: rms, signal: plant.q, reference: ref.q, window: [1, 10]}
plots:
  - file: pd_tracking.png
    title: PD tracking errors q - q_d
    panels:
      - {signals: ["plant.x[0]"], reference: ["ref.q[0]"], ylabel: "e1 (rad)", title: Link 1}
      - {signals: ["plant.x[1]"], reference: ["ref.q[1]"], ylabel: "e2 (rad)", title: Link 2}
