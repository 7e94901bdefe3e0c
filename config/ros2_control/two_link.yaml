# The two-link arm (Example 3, Theorem 3) driven as a ros2_control robot is: the controller
# reads a joint_state_broadcaster's JointState (the arm's joints shuffled, among a joint it does
# not control) and commands a JointGroupEffortController with std_msgs/Float64MultiArray; the
# simulator stands in for the robot (published_joints, command_interface). Wall time only (a
# Float64MultiArray has no stamp): scenario config/ros2_control/two_link.yaml --realtime.
# README "On a ros2_control robot" has the remaps to a real robot's topics.
controller:
  ros__parameters:
    law: theorem3
    plant: two_link
    rate_hz: 1000.0
    trigger: timer
    joints: [joint1, joint2]   # the robot's names, in the plant's order
    effort_output: float64_multi_array
    kv: 30.0                   # paper: Kv = 30 I
    lambda: [20.0, 20.0]       # paper: Lambda = 20 I
    F: 20.0                    # paper: F = 20 I
    effort_min: [-500.0]       # N m
    effort_max: [500.0]
    rbf:
      neurons: 30              # paper
      centre_low: [0.0, 0.0, 0.0, 0.0]
      centre_high: [1.0, 1.0, 1.0, 1.0]
      width: [1.0, 1.0, 1.0, 1.0]
      normalised: false
      seed: 1
      initial_weight: 0.0
reference:
  ros__parameters:
    plant: two_link
    joints: [joint1, joint2]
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
    published_joints: [gripper, joint2, joint1]   # as joint_state_broadcaster: any order
    command_interface: float64_multi_array
scenario:
  ros__parameters:
    description: Example 3 as a ros2_control robot (joint states in, Float64MultiArray out)
    plant: two_link
    duration_s: 10.0
    rms_after_s: 2.0
    paper_rms: [0.0004, 0.0006]
    figure: Figs. 8-9
