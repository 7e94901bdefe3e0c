# Example 3 (49)-(50), Theorem 3: two-link manipulator (links 2 and 3 of a PUMA 560), f unknown,
# g = M^-1 known. Paper: Figs. 8-9, RMS error 0.0004 (link 1) and 0.0006 (link 2). SI units.
# Not the paper's settings: wider Gaussians (sigma = 5) and F = 200 I, the settings that reach
# the paper's RMS (README, "Results"). Everything else as two_link.yaml.
controller:
  ros__parameters:
    law: theorem3
    plant: two_link
    rate_hz: 1000.0
    kv: 30.0                   # paper: Kv = 30 I
    lambda: [20.0, 20.0]       # paper: Lambda = 20 I
    F: 200.0                   # paper: 20 I; 200 I reaches the paper's RMS
    effort_min: [-500.0]       # N m
    effort_max: [500.0]
    rbf:
      neurons: 30              # paper
      centre_low: [0.0, 0.0, 0.0, 0.0]   # paper: centres random in [0, 1]
      centre_high: [1.0, 1.0, 1.0, 1.0]
      width: [5.0, 5.0, 5.0, 5.0]   # covers the trajectory's range of z
      normalised: false
      seed: 1
      initial_weight: 0.0
reference:
  ros__parameters:
    plant: two_link
    kind: sine                 # paper: (pi/6 sin 2t, pi/6 cos 2t)
    order: 2
    amplitude: [0.5235987755982988, 0.5235987755982988]
    frequency_hz: [0.3183098861837907, 0.3183098861837907]   # 2 rad/s
    phase: [0.0, 1.5707963267948966]
two_link_sim:
  ros__parameters:
    rate_hz: 1000.0
    substeps: 1
    initial_state: [0.0, 0.5235987755982988, 1.0471975511965976, 0.0]  # on z1d(0), z2d(0)
scenario:
  ros__parameters:
    description: Example 3, Theorem 3, wider RBF and F = 200 I (reaches the paper)
    plant: two_link
    duration_s: 10.0
    rms_after_s: 2.0
    paper_rms: [0.0004, 0.0006]
    figure: Figs. 8-9
