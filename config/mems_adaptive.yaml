# Example 2 (44)-(48), Theorem 1 on the MEMS electrostatic actuator (relative degree 3),
# set point gap = 0.5, with the output disturbances of Fig. 5 (a one-time 0.2 at t = 20 s)
# and Fig. 7 (a sine of magnitude 0.1 for 0.3 s, here at t = 30 s). Compare mems_lqr.yaml.
# Units are the paper's (Table 1: mm, mg, s, V), not SI.
controller:
  ros__parameters:
    law: theorem1
    plant: mems
    rate_hz: 1000.0
    kv: 30.0                   # paper
    lambda: [15.0, 10.0]       # paper: lambda_1, lambda_2
    F: 0.5                     # paper: F = 0.5 I
    effort_min: [0.0]          # V_in >= 0 keeps Q >= 0, where g(x) of (48) holds
    effort_max: [1.0]
    rbf:
      neurons: 30              # paper
      centre_low: [0.0, 0.0, 0.0]   # paper: centres random in [0, 1]
      centre_high: [1.0, 1.0, 1.0]
      width: [1.0, 1.0, 1.0]
      normalised: false
      seed: 1
      initial_weight: 0.0
reference:
  ros__parameters:
    plant: mems
    kind: constant             # paper: gap = 0.5, x3d = 0
    order: 3
    offset: [0.5]
mems_sim:
  ros__parameters:
    rate_hz: 1000.0
    substeps: 1
    initial_state: [5.0, 0.875, 0.0]   # (Q, gap, gap'): at rest at Q = 5
    disturbance_kinds: [step, sine]
    disturbance_times_s: [20.0, 30.0]
    disturbance_magnitudes: [0.2, 0.1]
    disturbance_durations_s: [0.0, 0.3]
    disturbance_frequencies_hz: [3.3333333333333335, 3.3333333333333335]  # one period
scenario:
  ros__parameters:
    description: Example 2, MEMS actuator, Theorem 1, output disturbances at 20 s and 30 s
    plant: mems
    duration_s: 40.0
    rms_after_s: 10.0
    paper_rms: [0.0]           # the paper gives figures only
    figure: Figs. 5-7
