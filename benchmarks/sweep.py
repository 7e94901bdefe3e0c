"""
Sweep throughput: one offline run, a plain numpy script and 256 loops batched, side by side.

The 256 loops run in one process and on the local executor.

::

    python -m benchmarks.sweep [--duration S] [--repeats N]

Throughput is runs x simulated seconds per wall second (one run's multiple of real time). The
256 loops are Example 1 with Theorem 1 (``config/example1_f_unknown.yaml``) on a 16 x 16 grid
of kv and lambda around the paper's gains.
"""

import argparse
import json
import os
from pathlib import Path
import sys
import time
from typing import Dict, List, Optional

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / 'config' / 'example1_f_unknown.yaml'
#: The batch of the issue: 256 Example 1 loops.
GRID = ('kv=10:40:16', 'lambda=7.5:30:16')
#: The target: the batch's throughput over the single run's, on this machine's cores.
THROUGHPUT_TARGET = 50.0


def _median(values: List[float]) -> float:
    ordered = sorted(values)
    return ordered[len(ordered) // 2]


def single(duration_s: float) -> float:
    """Return the offline runner's throughput on one run (its multiple of real time)."""
    from adaptive_rbf_control.config import load_scenario
    from adaptive_rbf_control.offline import run_offline
    scenario = load_scenario(SCENARIO)
    started = time.perf_counter()
    run_offline(scenario, duration_s=duration_s)
    return duration_s / (time.perf_counter() - started)


def plain(duration_s: float) -> float:
    """Return the plain numpy script's throughput (:mod:`benchmarks.plain`)."""
    from benchmarks import plain as script
    steps_per_s, _ = script.run(duration_s)
    return steps_per_s / 1000.0


def batch(duration_s: float, workers: Optional[int]) -> float:
    """Return the throughput of the 256 loops: in this process (``workers`` None) or not."""
    from adaptive_rbf_control.config import load_scenario
    from adaptive_rbf_control.sweep import execute, points
    scenario = load_scenario(SCENARIO)
    chosen = points.grid([points.parse_axis(text, 'theorem1') for text in GRID])
    started = time.perf_counter()
    if workers is None:
        outcomes = execute.run_points(scenario, chosen, duration_s, progress=False)
    else:
        with execute.executor_of('local', workers) as pool:
            outcomes = execute.run_points(scenario, chosen, duration_s, executor=pool,
                                          progress=False)
    elapsed = time.perf_counter() - started
    if not all(outcome.batched for outcome in outcomes):
        raise RuntimeError('the benchmark points were not batched')
    return len(chosen) * duration_s / elapsed


def measure(duration_s: float, repeats: int) -> Dict[str, float]:
    """Return the median throughput of each kind, the kinds measured in turns."""
    workers = os.cpu_count() or 1
    kinds = {'plain': lambda: plain(duration_s), 'single': lambda: single(duration_s),
             'batch': lambda: batch(duration_s, None),
             'local': lambda: batch(duration_s, workers)}
    seen: Dict[str, List[float]] = {name: [] for name in kinds}
    for _ in range(repeats):
        for name, run in kinds.items():
            seen[name].append(run())
    result = {name: _median(values) for name, values in seen.items()}
    result['workers'] = workers
    result['points'] = 256
    return result


def main(argv: Optional[List[str]] = None) -> int:
    """Print the figures as JSON."""
    parser = argparse.ArgumentParser(prog='python -m benchmarks.sweep')
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args(argv)
    print(json.dumps(measure(args.duration, args.repeats), indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
