# Example 1 (43), Theorem 1: f unknown, g known. Paper: Fig. 3, RMS error 0.001.
# Every choice the paper leaves open is set here, once; README "Choices" says why.
controller:
  ros__parameters:
    law: theorem1
    plant: benchmark
    rate_hz: 1000.0            # open in the paper; 1 kHz, the rate of the ROS loop
    kv: 20.0                   # paper
    lambda: [15.0]             # paper: lambda_1
    F: 1.0                     # paper: F = I
    effort_min: [-100.0]
    effort_max: [100.0]
    rbf:
      neurons: 30              # paper
      centre_low: [0.0, 0.0]   # paper: centres random in [0, 1]
      centre_high: [1.0, 1.0]
      width: [1.0, 1.0]        # open in the paper
      normalised: false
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
    description: Example 1, Theorem 1 (f unknown, g known), paper settings
    plant: benchmark
    duration_s: 10.0           # open in the paper (Fig. 3 shows 10 s)
    rms_after_s: 2.0
    paper_rms: [0.001]
    figure: Fig. 3
