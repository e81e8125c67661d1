# yaml-language-server: $schema=../build/schemas/sweep.json
# Table 5-1 with the model/experiment mismatch on link 2 made visible (issue 26):
#   fmuloop sweep diagrams/ch5_ofb.yaml diagrams/ch5_table5_1_link2.yaml
# The first two rows are ch5_table5_1.yaml's (the printed model of (4-41): Fd = diag(5.3, 1.1),
# Fs = diag(8.45, 2.35), the default everywhere). The paper's proposed link-2 torque, 0.694
# N m RMS, is below what the printed model needs to follow x_d2 at all: its inverse dynamics
# along x_d (10-20 s) is 2.303 N m RMS, of which the inertia and Coriolis terms alone are
# 0.450 N m (viscous friction added: 0.999; static friction added: 1.529). So the hardware
# of section 5.6 is not the printed model. The last two rows run the same controllers on the
# robot with link 2's printed friction removed (Fd2 = Fs2 = 0; link 1 unchanged), printed
# beside the same paper rows.
variants:
  - {label: PID, diagram: ch5_pid.yaml}
  - {label: proposed}
  - label: PID, no link-2 friction
    diagram: ch5_pid.yaml
    blocks.plant.params.fd: [5.3, 0]
    blocks.plant.params.fs: [8.45, 0]
  - label: proposed, no link-2 friction
    blocks.plant.params.fd: [5.3, 0]
    blocks.plant.params.fs: [8.45, 0]
table:
  title: "Table 5-1, printed model and link 2 without friction: steady-state (10-20 s) RMS tracking error (deg) and torque (N m)"
  columns:
    "error link 1 (deg)": "ss_rms_error[0]"
    "error link 2 (deg)": "ss_rms_error[1]"
    "torque link 1 (N m)": "ss_rms_torque[0]"
    "torque link 2 (N m)": "ss_rms_torque[1]"
  reference:
    PID: [0.4538, 0.2700, 6.5805, 2.4133]
    proposed: [0.1743, 0.1740, 6.3484, 0.6944]
    PID, no link-2 friction: [0.4538, 0.2700, 6.5805, 2.4133]
    proposed, no link-2 friction: [0.1743, 0.1740, 6.3484, 0.6944]
  reference_label: paper
  digits: 4
