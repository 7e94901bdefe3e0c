"""
Direct adaptive RBF neural control of affine nonlinear systems (Kar and Behera 2009).

The modules at this level (``rbf``, ``filtered_error``, ``laws``, ``baselines``, ``references``,
``metrics``) are the ROS-free control core; the ROS 2 nodes live in ``nodes``.
"""
