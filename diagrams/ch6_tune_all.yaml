# yaml-language-server: $schema=../build/schemas/tune.json
# fmuloop tune diagrams/ch6_delay.yaml diagrams/ch6_tune_all.yaml --backend compiled --workers 2 --out results/ch6-tune-all
# The gains section 6.6 leaves out, chosen against ALL FOUR rows of Table 6-1 at once (issue
# 26): every evaluation runs the four delays of ch6_table6_1.yaml (its variants are the
# scenarios) and scores each row by the RMS relative distance of its four cells to the
# paper's (the table's reference rows); the objective is the sum over the rows. ch6_tune.yaml
# (one row only) stays beside it; Table 6-2 is then predicted with these gains untouched.
# The parameters and bounds are ch6_tune.yaml's, but k up to 1000 (RK4 at 1 ms stays stable
# to k ~ 2000) and alpha up to 100; the starts are the one-row gains (in the first DE
# population). Runs of 10-30 s are ~0.1 s of compiled loop each, so the whole of Table 6-1 is
# affordable per evaluation: 936 evaluations (3744 runs) took 47 min on 2 loaded cores, in
# three sittings (resumed from history.csv after the two later stages were added). Best
# objective 1.4006 (the one-row gains: 1.4171): ch6_delay_fit_all.yaml.
parameters:
  k1:
    set: [blocks.filter.params.k.0, blocks.dnn.params.k.0, blocks.ctrl.params.k.0]
    bounds: [5, 1000]
    log: true
    start: 248.5
  k2:
    set: [blocks.filter.params.k.1, blocks.dnn.params.k.1, blocks.ctrl.params.k.1]
    bounds: [5, 1000]
    log: true
    start: 24.79
  alpha1:
    set: [blocks.filter.params.alpha.0, blocks.dnn.params.alpha.0, blocks.ctrl.params.alpha.0]
    bounds: [1, 100]
    log: true
    start: 6.09
  alpha2:
    set: [blocks.filter.params.alpha.1, blocks.dnn.params.alpha.1, blocks.ctrl.params.alpha.1]
    bounds: [1, 100]
    log: true
    start: 15.11
  gamma_w: {set: blocks.dnn.params.gamma_w, bounds: [0.01, 100], log: true, start: 0.5958}
  gamma_v: {set: blocks.dnn.params.gamma_v, bounds: [0.01, 100], log: true, start: 0.5823}
  neurons: {set: blocks.dnn.params.L, bounds: [3, 16], integer: true, start: 12}
  run_length: {set: simulation.stop_time, bounds: [10, 30], integer: true, start: 20}
scenarios: ch6_table6_1.yaml     # the four delays; the targets are its table's paper rows
objective:
  distance: reference
  combine: sum
  penalty: 10000
optimizer:
  - {method: differential_evolution, budget: 320, options: {popsize: 4, seed: 1}}
  - {method: nelder_mead, budget: 240, options: {step: 0.05}}
  - {method: differential_evolution, budget: 256, options: {popsize: 8, seed: 2}}
  - {method: nelder_mead, budget: 120, options: {step: 0.05}}
