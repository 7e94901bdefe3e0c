# Example 1 with the PID baseline: the linear part of Theorem 1's law, (kv + lambda_1) e' +
# kv lambda_1 e with kv = 20, lambda_1 = 15, divided by the mean of g (2), plus integral action.
# No model of f or g. Same plant, reference and start as example1_f_unknown.yaml.
controller:
  ros__parameters:
    law: pid
    plant: benchmark
    rate_hz: 1000.0
    kp: [150.0]
    ki: [500.0]
    kd: [17.5]
    anti_windup: back_calculation
    effort_min: [-100.0]
    effort_max: [100.0]
reference:
  ros__parameters:
    plant: benchmark
    kind: sine
    order: 2
    amplitude: [1.0]
    frequency_hz: [1.0]
siso_sim:
  ros__parameters:
    rate_hz: 1000.0
    substeps: 4
    initial_state: [0.0, 6.283185307179586]  # open: on the reference, (y_d, y_d')(0)
scenario:
  ros__parameters:
    description: Example 1, PID baseline
    plant: benchmark
    duration_s: 10.0
    rms_after_s: 2.0
    paper_rms: [0.0]
    figure: ''
