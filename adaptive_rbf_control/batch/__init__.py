"""
Closed loops stepped in batches: many controllers and plants as arrays with a leading batch axis.

:func:`adaptive_rbf_control.batch.loop.run_batch` runs the loops of many scenarios (a sweep's
points) as one: the batch forms of the laws (:mod:`.siso`: Theorems 1 and 2; :mod:`.mimo`:
Theorem 3) and of the simulator (:class:`plant_sims.batch.
BatchSimulator`) step every loop with one call per tick, giving each the single run's numbers.
"""
