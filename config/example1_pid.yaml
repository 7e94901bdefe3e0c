# Example 1 with the PID baseline, no model of f or g. Gains by pole placement on x'' = g u with
# g = 2 (the mean of g): closed-loop poles at -kv = -20 and -lambda_1 = -15 (those of Theorem 1's
# error dynamics) plus -10 for the integral: s^3 + 45 s^2 + 650 s + 3000 = 0, so kd = 45/2,
# kp = 650/2, ki = 3000/2. Same plant, reference and start as example1_f_unknown.yaml.
controller:
  ros__parameters:
    law: pid
    plant: benchmark
    rate_hz: 1000.0
    kp: [325.0]
    ki: [1500.0]
    kd: [22.5]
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
    substeps: 1
    initial_state: [0.0, 6.283185307179586]  # open: on the reference, (y_d, y_d')(0)
scenario:
  ros__parameters:
    description: Example 1, PID baseline
    plant: benchmark
    duration_s: 10.0
    rms_after_s: 2.0
    paper_rms: [0.0]
    figure: ''
