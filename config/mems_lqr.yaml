# Example 2: the LQR the paper compares with, designed on the linearisation of (44)-(45)
# about (Q, gap, gap') = (10, 0.5, 0), V_in = 0.05; same plant, start and disturbances as
# mems_adaptive.yaml. The paper takes its weights from its ref. [16] and does not print them.
controller:
  ros__parameters:
    law: lqr
    plant: mems
    rate_hz: 1000.0
    lqr_set_point: [0.5]
    lqr_q: [1.0, 100.0, 1.0]   # (Q, gap, gap'); README "Choices"
    lqr_r: [1.0]
    lqr_discrete: true
    effort_min: [0.0]
    effort_max: [1.0]
reference:
  ros__parameters:
    plant: mems
    kind: constant
    order: 3
    offset: [0.5]
mems_sim:
  ros__parameters:
    rate_hz: 1000.0
    substeps: 1
    initial_state: [5.0, 0.875, 0.0]
    disturbance_kinds: [step, sine]
    disturbance_times_s: [20.0, 30.0]
    disturbance_magnitudes: [0.2, 0.1]
    disturbance_durations_s: [0.0, 0.3]
    disturbance_frequencies_hz: [3.3333333333333335, 3.3333333333333335]
scenario:
  ros__parameters:
    description: Example 2, MEMS actuator, LQR baseline, output disturbances at 20 s and 30 s
    plant: mems
    duration_s: 40.0
    rms_after_s: 10.0
    paper_rms: [0.0]
    figure: Figs. 5-7
