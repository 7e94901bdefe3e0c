"""
``replay``: look at recordings of the control loop, offline, and play them back.

The modules, one per job:

- :mod:`.load`: :func:`~.load.load` a recording into a :class:`~.load.LoadedRun` (arrays,
  parameters, parameter changes, disturbances);
- :mod:`.analyze`: :func:`~.analyze.analyze` (metrics), :func:`~.analyze.to_run_result`,
  the ``info`` and table texts;
- :mod:`.plot`: :func:`~.plot.plot` one run's figures, :func:`~.plot.compare` several;
- :mod:`.play`: :func:`~.play.play` the recorded bytes back over ROS (needs rclpy);
- :mod:`.cli`: the ``replay`` command (``python -m adaptive_rbf_control.replay``).

Everything but ``play`` is ROS-free.
"""
