"""
Many closed loops of one scenario file at once: the offline runner's loop over a batch.

::

    outcomes = run_batch([scenario_a, scenario_b, ...], duration_s=10.0)
    outcomes[0].figures['rms'], outcomes[0].failed, outcomes[0].why

The scenarios differ in their controller sections only (a sweep's points). Those whose law has
a batch form (`BATCH_LAWS`) and whose structure matches are stepped together: one call of the
batch law and one of the batch simulator per tick for all of them, in the order of
:func:`adaptive_rbf_control.offline.run_offline` (state, controller, effort, plant), so each
gives the single run's numbers; the others run one by one with ``run_offline``. A loop that is
refused by its law (a non-finite state, effort or update), leaves the plant's valid region or
diverges (its RMS error or effort overflows) is a result, ``failed`` with the reason, never an
exception.
"""

from dataclasses import dataclass, field
import importlib
from typing import Dict, List, Optional, Sequence

from adaptive_rbf_control import metrics, timebase
from adaptive_rbf_control.config import Scenario
from adaptive_rbf_control.offline import (
    build_loop, disturbance_events, run_offline, RunResult, summarise, ticks)
import numpy as np
from plant_sims.base import PlantModel
from plant_sims.batch import BatchSimulator

#: The laws with a batch form: ``law: (module, class)``.
BATCH_LAWS = {
    'theorem1': ('adaptive_rbf_control.batch.siso', 'BatchTheorem1'),
    'theorem2': ('adaptive_rbf_control.batch.siso', 'BatchTheorem2'),
    'theorem3': ('adaptive_rbf_control.batch.mimo', 'BatchTheorem3'),
}
#: What a loop's figures hold, each a list (one entry per output, input or event).
FIGURES = ('rms', 'rms_after', 'peak_error', 'peak_effort', 'rms_effort', 'tv_effort',
           'settling_s')


@dataclass
class Outcome:
    """
    The result of one loop of a batch.

    Attributes
    ----------
    figures : dict
        ``{name: list of float}`` for each of :data:`FIGURES` (None values where it failed):
        RMS error per output over the run and after ``rms_after_s``, peak error, peak and RMS
        effort per input, the effort's total variation sum |u_k - u_(k-1)| per input, and the
        settling time after each output disturbance.
    failed : bool
        The loop did not run to the end.
    why : str
        Why it failed ('' if it did not).
    batched : bool
        It was stepped in a batch (False: on its own, by ``run_offline``).

    """

    figures: Dict[str, list] = field(default_factory=dict)
    failed: bool = False
    why: str = ''
    batched: bool = False


def figures_of(result: RunResult, scenario: Scenario) -> Dict[str, list]:
    """Return the :data:`FIGURES` of one run (`offline.summarise` and the effort's)."""
    summary = summarise(result, scenario.scenario['rms_after_s'],
                        events=[time for time, _ in disturbance_events(scenario)],
                        band=scenario.scenario['settling_band'])
    effort = result.effort
    return {
        'rms': summary['rms'], 'rms_after': summary['rms_after'],
        'peak_error': summary['peak_error'], 'peak_effort': summary['peak_effort'],
        'rms_effort': [float(metrics.rms(effort[:, i])) for i in range(effort.shape[1])],
        'tv_effort': [float(np.abs(np.diff(effort[:, i])).sum())
                      for i in range(effort.shape[1])],
        'settling_s': summary['settling_s'],
    }


def outcome_of(result: RunResult, scenario: Scenario, batched: bool = False) -> Outcome:
    """Return a run's outcome: its figures, or failed if its error or effort overflowed."""
    with np.errstate(all='ignore'):
        figures = figures_of(result, scenario)
    overflowed = [name for name in ('rms', 'peak_error', 'peak_effort', 'rms_effort')
                  if not all(np.isfinite(figures[name]))]
    if overflowed:
        return Outcome(failed=True, batched=batched, why='diverged: %s not finite' % (
            ', '.join(overflowed)))
    return Outcome(figures=figures, batched=batched)


def run_single(scenario: Scenario, duration_s: Optional[float] = None) -> Outcome:
    """Run one loop with ``run_offline``; a refusal, a plant out of range, an overflow fail."""
    try:
        with np.errstate(all='ignore'):
            result = run_offline(scenario, duration_s=duration_s)
    except (ValueError, ArithmeticError) as error:
        return Outcome(failed=True, why=' '.join(str(error).split()))
    return outcome_of(result, scenario)


def batch_law(law: str):
    """Return the batch class of ``law``, or None if it has none."""
    where = BATCH_LAWS.get(law)
    if where is None:
        return None
    return getattr(importlib.import_module(where[0]), where[1])


def _structure(scenario: Scenario) -> tuple:
    """Return what loops stepped together must share: the law, the rate, the neuron count."""
    controller = scenario.controller
    return controller['law'], controller['rate_hz'], controller.get('rbf.neurons')


def run_batch(scenarios: Sequence[Scenario], duration_s: Optional[float] = None
              ) -> List[Outcome]:
    """
    Run every scenario's loop; return their outcomes, in order.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Of one scenario file (the same plant, reference and simulator), their controller
        sections changed (`adaptive_rbf_control.sweep.points.scenario_of`).
    duration_s : float, optional
        Simulated time; each scenario's own ``duration_s`` by default.

    """
    outcomes: List[Optional[Outcome]] = [None] * len(scenarios)
    groups: Dict[tuple, List[int]] = {}
    for index, scenario in enumerate(scenarios):
        groups.setdefault(_structure(scenario), []).append(index)
    for indices in groups.values():
        members = [scenarios[i] for i in indices]
        stepped = _run_group(members, duration_s)
        if stepped is None:
            stepped = [run_single(scenario, duration_s) for scenario in members]
        for index, outcome in zip(indices, stepped):
            outcomes[index] = outcome
    return outcomes


def _build(scenarios: Sequence[Scenario]) -> Optional[tuple]:
    """Return the batch law, simulator and the first loop, or None if they cannot batch."""
    kind = batch_law(scenarios[0].controller['law'])
    if kind is None:
        return None
    loops = []
    for scenario in scenarios:
        try:
            loops.append(build_loop(scenario))
        except ValueError:
            return None
    try:
        law = kind.of([loop.controller for loop in loops], plant=loops[0].plant)
        simulator = BatchSimulator.of([loop.simulator for loop in loops])
    except ValueError:
        return None
    return law, simulator, loops[0]


def _run_group(scenarios: Sequence[Scenario], duration_s: Optional[float]
               ) -> Optional[List[Outcome]]:
    """Step loops of one structure together; None if their law or plant has no batch form."""
    built = _build(scenarios)
    if built is None:
        return None
    law, simulator, first = built
    scenario = scenarios[0]
    plant = first.plant
    try:
        nominal_ns, steps = ticks(scenario, duration_s)
    except ValueError:
        return None
    size = len(scenarios)
    output_index = list(plant.output_index)
    if output_index == list(range(output_index[0], output_index[-1] + 1)):
        output_index = slice(output_index[0], output_index[-1] + 1)
    times = np.empty(steps)
    outputs = np.empty((steps, size, plant.n_outputs))
    desired = np.empty((steps, plant.n_outputs))
    efforts = np.empty((steps, size, plant.n_inputs))
    why: Dict[int, str] = {}
    alive = np.ones(size, dtype=bool)
    living = size
    step = getattr(law, 'step_unchecked', law.step)
    identity = type(plant).controller_state_batch is PlantModel.controller_state_batch
    controller_state = plant.controller_state_batch
    sample_at = first.reference.sample
    measure = simulator.measured_view
    advance = getattr(simulator, 'advance_unchecked', simulator.advance)
    count, ns_per_s = np.count_nonzero, timebase.NS_PER_S
    start_ns, period = simulator.t_ns, simulator.period_ns
    first_dt = timebase.tick_dt(start_ns, None, nominal_ns)
    later_dt = timebase.tick_dt(start_ns + period, start_ns, nominal_ns)
    with np.errstate(all='ignore'):
        for k in range(steps):
            now = (start_ns + k * period) / ns_per_s
            measured = measure()
            sample = sample_at(now)
            effort, ok = step(later_dt if k else first_dt,
                              measured if identity else controller_state(measured), sample,
                              alive)
            if count(ok) != living:
                for row in np.flatnonzero(alive & ~ok):
                    why[int(row)] = ('the law refused the step at t = %g s (step %d): a '
                                     'non-finite state, effort or update' % (now, k))
                alive &= ok
                living = count(alive)
            times[k] = now
            outputs[k] = measured[:, output_index]
            desired[k] = sample[:, 0]
            efforts[k] = effort
            valid = advance(effort, alive)
            if count(valid) != living:
                for row in np.flatnonzero(alive & ~valid):
                    why[int(row)] = simulator.failures.get(int(row), 'left the valid region')
                alive &= valid
                living = count(alive)
    outcomes = []
    for row in range(size):
        if row in why:
            outcomes.append(Outcome(failed=True, why=why[row], batched=True))
            continue
        result = RunResult(
            scenario=scenario.name, law=scenario.controller['law'], t=times,
            output=outputs[:, row, :], reference=desired, effort=efforts[:, row, :],
            internals=np.empty((steps, 0)), internal_names=(), state=np.empty((steps, 0)),
            output_names=tuple(plant.output_names), state_names=tuple(plant.state_names))
        outcomes.append(outcome_of(result, scenarios[row], batched=True))
    return outcomes
