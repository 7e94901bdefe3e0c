"""
Benchmarks of the control loop: tick cost, rate and jitter, latency, lockstep speed, CPU.

Run them with ``make bench`` (or ``make bench QUICK=1``); :mod:`benchmarks.run` prints the
table and writes it to BENCHMARKS.md. Every figure is a median over repeats, and every
comparison a ratio to a floor measured side by side in the same run.
"""
