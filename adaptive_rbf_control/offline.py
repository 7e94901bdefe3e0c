"""
Run a scenario without ROS, with the same objects and arithmetic as the loop over DDS.

Each controller period k, at t_k = k * period (integer nanoseconds):

1. the simulator's state goes through the same ``JointState`` fields the ``state`` topic
   carries (``to_joint_state`` / ``from_joint_state``),
2. the controller gets t_k, the measured dt (:func:`timebase.tick_dt`), its input and the
   reference sampled at t_k, and returns the effort,
3. the simulator integrates one period with that effort held (zero-order hold).

That is the order of the lockstep loop (simulator -> state -> controller -> effort ->
simulator), so an offline run and a lockstep run over DDS give the same numbers.
"""

from array import array
import dataclasses
from dataclasses import dataclass, field
import math
from typing import Callable, NamedTuple, Optional, Sequence, Tuple

from adaptive_rbf_control import factory, metrics, timebase
from adaptive_rbf_control.config import Scenario
from adaptive_rbf_control.laws import Controller
import numpy as np
from plant_sims import make_plant, make_simulator, PlantModel, Simulator


class Loop(NamedTuple):
    """The objects of a scenario's loop, as the nodes build them (see `build_loop`)."""

    plant: PlantModel
    controller: Controller
    controller_input: Callable[[np.ndarray], np.ndarray]
    reference: object
    simulator: Simulator


def build_loop(scenario: Scenario) -> Loop:
    """Return the plant, controller, its input map, reference and simulator of ``scenario``."""
    plant = make_plant(scenario.plant)
    return Loop(plant, factory.make_controller(scenario.controller, plant),
                factory.controller_input(scenario.controller, plant),
                factory.make_reference(scenario.reference, plant),
                make_simulator(scenario.simulator, plant))


@dataclass
class RunResult:
    """
    The time series of one run, one row per controller tick.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Tick times (s).
    output : ndarray, shape (K, m)
        The plant's outputs y at each tick, as the controller saw them.
    reference : ndarray, shape (K, m)
        The desired outputs y_d.
    effort : ndarray, shape (K, inputs)
        The effort applied over the following period.
    internals : ndarray, shape (K, len(internal_names))
        The controller's internals (e, r, u1, u2, f_hat, g_hat, weight norms, ...).
    state : ndarray, shape (K, states)
        The plant's physical state.

    """

    scenario: str
    law: str
    t: np.ndarray
    output: np.ndarray
    reference: np.ndarray
    effort: np.ndarray
    internals: np.ndarray
    internal_names: tuple
    state: np.ndarray
    output_names: tuple = field(default=())
    state_names: tuple = field(default=())

    @property
    def error(self) -> np.ndarray:
        """Return the tracking error e = y_d - y, shape (K, m)."""
        return self.reference - self.output

    def first(self, count: int) -> 'RunResult':
        """Return the first ``count`` ticks (a recording holds the few after the run's end)."""
        return dataclasses.replace(self, **{name: getattr(self, name)[:count] for name in (
            't', 'output', 'reference', 'effort', 'internals', 'state')})


def ticks(scenario: Scenario, duration_s: Optional[float] = None) -> Tuple[int, int]:
    """
    Return the loop's period (ns) and its number of ticks over ``duration_s`` (or the scenario's).

    Raises
    ------
    ValueError
        If the controller, the simulator and the reference run at different rates (the
        lockstep loop needs one period: the reference publishes the sample a period ahead).

    """
    nominal_ns = timebase.period_ns(scenario.controller['rate_hz'])
    for name, section in ((scenario.simulator_name, scenario.simulator),
                          ('reference', scenario.reference)):
        if timebase.period_ns(section['rate_hz']) != nominal_ns:
            raise ValueError('%s: controller rate_hz (%g) and %s rate_hz (%g) must be equal'
                             % (scenario.path, scenario.controller['rate_hz'], name,
                                section['rate_hz']))
    duration_s = scenario.scenario['duration_s'] if duration_s is None else duration_s
    return nominal_ns, int(round(duration_s * timebase.NS_PER_S / nominal_ns))


def run_offline(scenario: Scenario, duration_s: Optional[float] = None,
                progress: Optional[Callable[[float], None]] = None,
                progress_every_s: float = 1.0) -> RunResult:
    """
    Run ``scenario`` for ``duration_s`` simulated seconds (default: its ``duration_s``).

    Parameters
    ----------
    scenario : Scenario
        From :func:`adaptive_rbf_control.config.load_scenario`.
    duration_s : float, optional
        Simulated time; the scenario's own by default.
    progress : callable, optional
        Called with the simulated time every ``progress_every_s`` simulated seconds.
    progress_every_s : float
        How often (simulated seconds) ``progress`` is called.

    Raises
    ------
    ValueError
        If the controller, the simulator and the reference run at different rates (the
        lockstep loop needs one period: the reference publishes the sample a period ahead),
        or the plant leaves its valid region.

    """
    plant, controller, controller_input, reference, simulator = build_loop(scenario)
    nominal_ns, steps = ticks(scenario, duration_s)
    report_every = max(1, int(round(progress_every_s * timebase.NS_PER_S / nominal_ns)))

    names = tuple(controller.internal_names)
    # Rows appended to flat arrays of doubles and made numpy arrays once at the end: a numpy
    # row assignment per series and tick would cost more than the plant's integration, and
    # lists of rows keep every float alive as an object. The outputs are columns of the states.
    times, states, desired, efforts, internals = (array('d') for _ in range(5))
    previous_ns = None
    for k in range(steps):
        t_ns = simulator.t_ns
        # The simulator node publishes simulator.joint_state(); the controller node reads it
        # back with from_joint_state.
        position, velocity = simulator.joint_state()
        measured = plant.from_joint_state(position, velocity)
        now = timebase.seconds(t_ns)
        sample = reference.sample(now)
        result = controller.step(now, timebase.tick_dt(t_ns, previous_ns, nominal_ns),
                                 controller_input(measured), sample)
        previous_ns = t_ns
        applied = result.effort.tolist()
        times.append(now)
        states.extend(measured.tolist())
        desired.extend(sample[:, 0].tolist())
        efforts.extend(applied)
        internals.extend(result.internals)
        simulator.advance(applied)
        if progress is not None and (k + 1) % report_every == 0:
            progress(timebase.seconds(simulator.t_ns))
    t, reference_values, effort, internal_values, state = (
        np.array(rows, dtype=float).reshape(steps, width) for rows, width in (
            (times, 1), (desired, plant.n_outputs), (efforts, plant.n_inputs),
            (internals, len(names)), (states, plant.n_states)))
    output = state[:, list(plant.output_index)]
    return RunResult(scenario=scenario.name, law=scenario.controller['law'], t=t[:, 0],
                     output=output, reference=reference_values, effort=effort,
                     internals=internal_values,
                     internal_names=names, state=state, output_names=tuple(plant.output_names),
                     state_names=tuple(plant.state_names))


def disturbance_events(scenario) -> list:
    """Return (time, label) of the scenario's output disturbances, for the figures."""
    sim = scenario.simulator
    return [(time, '%s %g' % (kind, magnitude)) for kind, time, magnitude in zip(
        sim['disturbance_kinds'], sim['disturbance_times_s'], sim['disturbance_magnitudes'])
        if kind != 'none']


def settling_times(result: RunResult, events: Sequence[float], band: float) -> list:
    """
    Return, for each event time, how long output 0 takes to stay within ``band`` of y_d.

    Each event's window ends at the next event, so one disturbance does not count as the
    previous one's failure to settle; an event after the run's last tick has None.
    """
    times = []
    ends = list(events[1:]) + [math.inf]
    for start, end in zip(events, ends):
        if not len(result.t) or start > result.t[-1]:
            times.append(None)
            continue
        keep = result.t < end
        target = float(result.reference[np.searchsorted(result.t, start), 0])
        times.append(float(metrics.settling_time(result.t[keep], result.output[keep, 0],
                                                 target, start, band)))
    return times


def summarise(result: RunResult, rms_after_s: float, events: Sequence[float] = (),
              band: float = 0.01) -> dict:
    """
    Return the run's figures: RMS error per output (whole run and after adaptation), peaks.

    The "after adaptation" RMS is taken over t >= ``rms_after_s``; the paper does not say how
    its RMS was taken, so both are reported. ``events`` (disturbance times) add the settling
    time after each, into a band of half-width ``band`` around the reference.
    """
    error = result.error
    after = result.t >= rms_after_s
    return {
        'settling_s': settling_times(result, sorted(events), band),
        'settling_band': band,
        'scenario': result.scenario,
        'law': result.law,
        'outputs': list(result.output_names),
        'rms': [float(metrics.rms(error[:, j])) for j in range(error.shape[1])],
        'rms_after': [float(metrics.rms(error[after, j])) if after.any() else None
                      for j in range(error.shape[1])],
        'rms_after_s': rms_after_s,
        'peak_error': [float(metrics.peak(error[:, j])) for j in range(error.shape[1])],
        'peak_effort': [float(metrics.peak(result.effort[:, i]))
                        for i in range(result.effort.shape[1])],
        'duration_s': float(result.t[-1] - result.t[0]) if len(result.t) else 0.0,
        'ticks': int(len(result.t)),
    }
