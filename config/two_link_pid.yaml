# Example 3 with a PID per joint, no model. Gains by pole placement on theta_i'' = tau_i / m_ii with
# m_ii the diagonal of M at theta2 = 0 (6.94, 0.71): closed-loop poles at -Kv = -30 and
# -Lambda = -20 (those of Theorem 3's error dynamics) plus -10 for the integral:
# s^3 + 60 s^2 + 1100 s + 6000 = 0, so kd = 60 m_ii, kp = 1100 m_ii, ki = 6000 m_ii.
controller:
  ros__parameters:
    law: pid
    plant: two_link
    rate_hz: 1000.0
    kp: [7634.0, 781.0]
    ki: [41640.0, 4260.0]
    kd: [416.4, 42.6]
    anti_windup: back_calculation
    effort_min: [-500.0]
    effort_max: [500.0]
reference:
  ros__parameters:
    plant: two_link
    kind: sine
    order: 2
    amplitude: [0.5235987755982988, 0.5235987755982988]
    frequency_hz: [0.3183098861837907, 0.3183098861837907]
    phase: [0.0, 1.5707963267948966]
two_link_sim:
  ros__parameters:
    rate_hz: 1000.0
    substeps: 1
    initial_state: [0.0, 0.5235987755982988, 1.0471975511965976, 0.0]  # on z1d(0), z2d(0)
scenario:
  ros__parameters:
    description: Example 3, PID baseline per joint
    plant: two_link
    duration_s: 10.0
    rms_after_s: 2.0
    paper_rms: [0.0, 0.0]
    figure: ''
