# yaml-language-server: $schema=../build/schemas/sweep.json
# Table 6-1: RMS tracking and estimation errors for four time-varying input delays, the
# controller's delay (pred, used in e_z (6-7) and by the observer) equal to the plant's.
#   fmuloop sweep diagrams/ch6_delay.yaml diagrams/ch6_table6_1.yaml --out results/table6-1
# Gains: those of ch6_delay.yaml, tuned on the 2 sin(t/10) + 10 row only; the other rows are
# predictions. With the gains tuned on all four rows (this file is the scenarios of
# ch6_tune_all.yaml, its reference rows the targets):
#   fmuloop sweep diagrams/ch6_delay_fit_all.yaml diagrams/ch6_table6_1.yaml
variants:
  - label: 2 sin(t/10) + 5
    blocks.plant_delay.params.tau_ms: 2*sin(t/10) + 5
    blocks.pred.params.tau_ms: 2*sin(t/10) + 5
  - label: 2 sin(t/10) + 10
    blocks.plant_delay.params.tau_ms: 2*sin(t/10) + 10
    blocks.pred.params.tau_ms: 2*sin(t/10) + 10
  - label: 5 sin(t/2) + 10
    blocks.plant_delay.params.tau_ms: 5*sin(t/2) + 10
    blocks.pred.params.tau_ms: 5*sin(t/2) + 10
  - label: 5 sin(t/2) + 20
    blocks.plant_delay.params.tau_ms: 5*sin(t/2) + 20
    blocks.pred.params.tau_ms: 5*sin(t/2) + 20
table:
  title: "Table 6-1: RMS tracking (deg) and estimation (deg/s) errors; time delay tau(t) (ms)"
  columns:
    "tracking link 1": "rms_tracking[0]"
    "tracking link 2": "rms_tracking[1]"
    "estimation link 1": "rms_estimation[0]"
    "estimation link 2": "rms_estimation[1]"
  reference:
    2 sin(t/10) + 5: [0.1346, 0.1820, 0.0366, 0.1257]
    2 sin(t/10) + 10: [0.2278, 0.3024, 0.0491, 0.2050]
    5 sin(t/2) + 10: [0.2351, 0.3463, 0.0546, 0.2350]
    5 sin(t/2) + 20: [0.9134, 0.9350, 0.2097, 0.6255]
