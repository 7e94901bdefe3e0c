# Example 3's arm with a law beyond the paper that needs no model of it (law model_free: the
# filtered-error RBF controller of Lewis, Yesildirek and Liu (1996) with the regressor of Ge,
# Lee and Harris (1998); README "A MIMO law without a model"). Theorem 3's K_v, Lambda and
# network box; F and kappa are this law's own, chosen on this arm by an offline sweep of
# F in 1..200 and kappa in 0.01..1 (README): larger kappa leaks the weights before they learn
# gravity, smaller F learns too slowly and saturates the effort early on.
controller:
  ros__parameters:
    law: model_free
    plant: two_link
    rate_hz: 1000.0
    kv: 30.0                   # as Theorem 3's K_v = 30 I
    lambda: [20.0, 20.0]       # as Theorem 3's Lambda = 20 I
    F: 100.0
    kappa: 0.01                # e-modification
    kz: 0.0                    # no robust term: the e-modification bounds W
    effort_min: [-500.0]       # N m
    effort_max: [500.0]
    rbf:
      neurons: 30              # per network: phi_q on q (2 inputs), phi_z on (q, q') (4)
      centre_low: [0.0, 0.0, 0.0, 0.0]
      centre_high: [1.0, 1.0, 1.0, 1.0]
      width: [1.0, 1.0, 1.0, 1.0]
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
    description: Example 3's arm, the model-free law (beyond the paper)
    plant: two_link
    duration_s: 10.0
    rms_after_s: 2.0
    paper_rms: [0.0]           # the paper has no such law
    figure: ''
