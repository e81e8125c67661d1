# yaml-language-server: $schema=../build/schemas/sweep.json
# Table 6-2: the controller keeps tau(t) = 2 sin(t/10) + 10 ms (pred, the e_z of (6-7) and the
# observer's u_tau) while the delay the plant sees is varied in magnitude (the sine's amplitude
# 2 ms) and/or offset (10 ms) by the percentages of the table.
#   fmuloop sweep diagrams/ch6_delay.yaml diagrams/ch6_table6_2.yaml --out results/table6-2
# Gains: those of ch6_delay.yaml (tuned on Table 6-1's 2 sin(t/10) + 10 row), untouched; or
# those tuned on all of Table 6-1:
#   fmuloop sweep diagrams/ch6_delay_fit_all.yaml diagrams/ch6_table6_2.yaml
variants:
  - {label: -30% magnitude, blocks.plant_delay.params.tau_ms: 1.4*sin(t/10) + 10}
  - {label: -10% magnitude, blocks.plant_delay.params.tau_ms: 1.8*sin(t/10) + 10}
  - {label: 0% magnitude, blocks.plant_delay.params.tau_ms: 2*sin(t/10) + 10}
  - {label: 10% magnitude, blocks.plant_delay.params.tau_ms: 2.2*sin(t/10) + 10}
  - {label: 30% magnitude, blocks.plant_delay.params.tau_ms: 2.6*sin(t/10) + 10}
  - {label: 10% offset, blocks.plant_delay.params.tau_ms: 2*sin(t/10) + 11}
  - {label: 30% offset, blocks.plant_delay.params.tau_ms: 2*sin(t/10) + 13}
  - {label: "10% magnitude, 10% offset", blocks.plant_delay.params.tau_ms: 2.2*sin(t/10) + 11}
table:
  title: "Table 6-2: RMS tracking (deg) and estimation (deg/s) errors; plant delay vs the controller's 2 sin(t/10) + 10 ms"
  columns:
    "tracking link 1": "rms_tracking[0]"
    "tracking link 2": "rms_tracking[1]"
    "estimation link 1": "rms_estimation[0]"
    "estimation link 2": "rms_estimation[1]"
  reference:
    -30% magnitude: [0.2237, 0.2567, 0.0470, 0.1722]
    -10% magnitude: [0.2278, 0.2710, 0.0491, 0.1818]
    0% magnitude: [0.2278, 0.3024, 0.0491, 0.2050]
    10% magnitude: [0.2322, 0.3040, 0.0516, 0.2053]
    30% magnitude: [0.2342, 0.3119, 0.0531, 0.2105]
    10% offset: [0.2429, 0.3489, 0.0577, 0.2350]
    30% offset: [0.2783, 0.4815, 0.0705, 0.3288]
    "10% magnitude, 10% offset": [0.2641, 0.3023, 0.0626, 0.2021]
