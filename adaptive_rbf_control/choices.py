"""
The names of every choice a user makes, defined once.

The laws, the baselines and the parameter tables (:mod:`adaptive_rbf_control.parameters`)
import them from here, so a choice is spelt in one place. Plain tuples of strings: importing
this module imports nothing.
"""

#: The control laws and baselines, by the name the ``law`` parameter takes.
LAWS = ('theorem1', 'theorem2', 'theorem3', 'model_free', 'pid', 'lqr')
#: The adaptive laws of the paper.
ADAPTIVE_LAWS = ('theorem1', 'theorem2', 'theorem3')
#: The laws with RBF networks: the paper's and the model-free MIMO law (beyond the paper).
NETWORK_LAWS = ADAPTIVE_LAWS + ('model_free',)
#: Robust modifications of the weight update laws.
ROBUST_MODIFICATIONS = ('none', 'sigma', 'e_modification')
#: Switching functions of the sliding term u2 of Theorem 2.
SLIDING_SWITCHES = ('sign', 'saturation', 'tanh')
#: Projections of the g network of Theorem 2.
PROJECTIONS = ('discrete_safe', 'paper')
#: Anti-windup schemes of the PID baseline.
ANTI_WINDUP = ('back_calculation', 'clamping')
#: What a node applies when it has no valid command to apply.
SAFE_EFFORTS = ('zero', 'hold')
#: What the controller does when the reference stops coming while the state is valid.
REFERENCE_LOSSES = ('hold', 'safe_effort')
#: When the controller computes: on its timer or on each state.
TRIGGERS = ('timer', 'state')
#: Reference trajectories.
REFERENCE_KINDS = ('sine', 'constant', 'smooth_step')
#: Output disturbances of the simulator (``none``: no disturbance).
DISTURBANCE_KINDS = ('none', 'step', 'sine')
#: How an effort goes out or comes in: this package's stamped sensor_msgs/JointState, or the
#: std_msgs/Float64MultiArray a ros2_control JointGroupEffortController takes.
EFFORT_INTERFACES = ('joint_state', 'float64_multi_array')
