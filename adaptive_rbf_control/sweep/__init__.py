"""
Gain sweeps: many offline closed loops of one scenario, batched, and the best as a file.

``sweep CONFIG.yaml --set kv=5:50:10 --set lambda=5,10,20`` (:mod:`.cli`) reads the points
(:mod:`.points`), runs them in batches on an executor (:mod:`.execute`, the loops of
:mod:`adaptive_rbf_control.batch`) and writes the table, ``best.yaml`` and the figures
(:mod:`.table`, :mod:`adaptive_rbf_control.figures`).
"""
