"""
A sweep's points run in batches on a ``concurrent.futures`` executor, with a progress bar.

::

    outcomes = run_points(scenario, points, duration_s=10.0)               # local processes
    with executor_of('dask://10.0.0.5:8786') as pool:
        outcomes = run_points(scenario, points, executor=pool)             # a Dask cluster

The points are cut into contiguous chunks (at least one per worker, at most ``batch`` points
each); a chunk is one `adaptive_rbf_control.batch.loop.run_batch` call in one worker, so the
outcomes are the same whatever the executor and the number of workers.
"""

import concurrent.futures
import contextlib
import math
import os
from typing import Iterator, List, Optional, Sequence, Tuple

from adaptive_rbf_control.batch.loop import Outcome, run_batch
from adaptive_rbf_control.config import Scenario
from adaptive_rbf_control.sweep.points import Point, scenario_of
from tqdm import tqdm

#: The most points one batch steps together.
BATCH = 256
#: How an executor is named on the command line: ``local`` or ``dask://HOST:PORT``.
DASK_SCHEME = 'dask://'
#: How long a Dask scheduler has to answer (s).
CONNECT_S = 30


def chunks(count: int, workers: int, batch: int = BATCH) -> List[Tuple[int, int]]:
    """Return contiguous (start, stop) ranges: at least ``workers``, each <= ``batch`` long."""
    if count <= 0:
        return []
    parts = min(count, max(workers, math.ceil(count / batch)))
    edges = [round(count * i / parts) for i in range(parts + 1)]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def run_chunk(scenario: Scenario, points: Sequence[Point],
              duration_s: Optional[float] = None) -> List[Outcome]:
    """Run the points of one chunk as one batch; a point whose values are refused is failed."""
    outcomes: List[Optional[Outcome]] = [None] * len(points)
    valid, where = [], []
    for index, point in enumerate(points):
        try:
            valid.append(scenario_of(scenario, point))
            where.append(index)
        except ValueError as error:
            outcomes[index] = Outcome(failed=True, why=' '.join(str(error).split()))
    for index, outcome in zip(where, run_batch(valid, duration_s)):
        outcomes[index] = outcome
    return outcomes


@contextlib.contextmanager
def executor_of(name: str = 'local', workers: Optional[int] = None
                ) -> Iterator[concurrent.futures.Executor]:
    """
    Yield the executor ``name`` says: ``local`` processes, or a Dask cluster's.

    ``local``: ``workers`` processes (default one per CPU); ``dask://HOST:PORT``: the client
    executor of the Dask scheduler there.

    Raises
    ------
    ValueError
        For another name, ``dask://`` without dask.distributed installed (it names the extra
        that brings it), or no scheduler answering there within :data:`CONNECT_S`.

    """
    if name == 'local':
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers or os.cpu_count()) \
                as pool:
            yield pool
        return
    if not name.startswith(DASK_SCHEME) or len(name) == len(DASK_SCHEME):
        raise ValueError('--executor must be local or dask://HOST:PORT (got %r)' % name)
    try:
        from distributed import Client
    except ImportError:
        raise ValueError('--executor %s needs dask.distributed: pip install '
                         '"adaptive_rbf_control[dask]" (or: pip install distributed)' % name
                         ) from None
    address = 'tcp://' + name[len(DASK_SCHEME):]
    try:
        client = Client(address, timeout=CONNECT_S)
    except (OSError, TimeoutError) as error:
        raise ValueError('--executor %s: no Dask scheduler answers at %s (%s)' % (
            name, address, ' '.join(str(error).split()))) from None
    try:
        yield client.get_executor()
    finally:
        client.close()


def _workers(executor: Optional[concurrent.futures.Executor], workers: Optional[int]) -> int:
    if workers:
        return workers
    client = getattr(executor, '_client', None)
    if client is not None:
        return max(1, sum(client.nthreads().values()))
    return getattr(executor, '_max_workers', None) or os.cpu_count() or 1


def run_points(scenario: Scenario, points: Sequence[Point], duration_s: Optional[float] = None,
               executor: Optional[concurrent.futures.Executor] = None,
               workers: Optional[int] = None, batch: int = BATCH,
               progress: Optional[bool] = None) -> List[Outcome]:
    """
    Return the outcome of every point, in order.

    Parameters
    ----------
    scenario : Scenario
        The scenario file the points change.
    points : sequence of Point
        From `adaptive_rbf_control.sweep.points.grid` or ``draw``.
    duration_s : float, optional
        Simulated time of each run; the scenario's by default.
    executor : concurrent.futures.Executor, optional
        Where the chunks run; None: in this process, one chunk after the other.
    workers : int, optional
        How many chunks may run at once (default: the executor's workers, 1 without one).
    batch : int
        The most points of one chunk.
    progress : bool, optional
        Show a progress bar (points done, time left); None: only on a terminal.

    """
    parts = chunks(len(points), _workers(executor, workers) if executor else 1, batch)
    outcomes: List[Optional[Outcome]] = [None] * len(points)
    bar = tqdm(total=len(points), unit='point', disable=None if progress is None
               else not progress, desc=scenario.name, leave=True)
    try:
        if executor is None:
            for start, stop in parts:
                outcomes[start:stop] = run_chunk(scenario, points[start:stop], duration_s)
                bar.update(stop - start)
        else:
            futures = {executor.submit(run_chunk, scenario, list(points[start:stop]),
                                       duration_s): (start, stop) for start, stop in parts}
            for future in concurrent.futures.as_completed(futures):
                start, stop = futures[future]
                outcomes[start:stop] = future.result()
                bar.update(stop - start)
    finally:
        bar.close()
    return outcomes
