# Example 1 (43), Theorem 2: f and g unknown. Paper: Fig. 4, RMS error 0.005.
# Every choice the paper leaves open is set here, once; README "Choices" says why.
controller:
  ros__parameters:
    law: theorem2
    plant: benchmark
    rate_hz: 1000.0            # open in the paper; 1 kHz, the rate of the ROS loop
    kv: 20.0                   # paper
    lambda: [15.0]             # paper: lambda_1
    F: 5.0                     # paper: F = 5 I
    G: 1.0                     # paper: G = I
    g_l: 1.0                   # paper
    g_hat_initial: 2.0         # paper: g_hat(0) > g_l; 2 is the mean of g
    projection: discrete_safe  # paper form: "paper"
    sliding_switch: saturation # paper: sign, which chatters at the tick rate (README)
    boundary_layer: 0.05
    effort_min: [-100.0]
    effort_max: [100.0]
    rbf:
      neurons: 30              # paper
      centre_low: [0.0, 0.0]   # paper: centres random in [0, 1]
      centre_high: [1.0, 1.0]
      width: [1.0, 1.0]        # open in the paper
      normalised: false
      normalised_g: true       # open in the paper: g_hat a convex combination of P (README)
      seed: 1
      initial_weight: 0.0      # paper: "very small"
reference:
  ros__parameters:
    plant: benchmark
    kind: sine                 # paper: unit amplitude, 1 Hz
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
    description: Example 1, Theorem 2 (f and g unknown), paper settings
    plant: benchmark
    duration_s: 10.0           # open in the paper (Fig. 4 shows 10 s)
    rms_after_s: 2.0
    paper_rms: [0.005]
    figure: Fig. 4
