"""
Tick cost of each law in the core, against the floor of its RBF networks (no ROS).

Every law steps on the inputs of a real run: the offline runner closes the loop of the law's
scenario once, and the ticks (t, dt, controller input, reference sample) are replayed through a
fresh controller, so the weights, the projection of Theorem 2 and the effort limits go through
what they do in the loop. The floor replays the same states through the law's own networks:
per network, one ``basis`` evaluation, one output product and one weight update
(``basis + dot + axpy``), the arithmetic no implementation of the law can skip. Law and floor
alternate within each repeat, so the ratio of their medians is measured side by side.

Notes
-----
A tick's time is ``time.perf_counter_ns`` around one call (its own cost, about 0.1 us, is in
both the law's and the floor's figures). Medians are taken over the ticks of a repeat, then
the median over repeats is reported; p99 is over the ticks of all repeats.

"""

from dataclasses import dataclass
from pathlib import Path
import time
from typing import Callable, Dict, List, Sequence, Tuple

from adaptive_rbf_control import factory, timebase
from adaptive_rbf_control.config import load_scenario
from adaptive_rbf_control.offline import run_offline
import numpy as np
from plant_sims import make_plant

CONFIG = Path(__file__).resolve().parents[1] / 'config'
#: The scenario whose loop each law is measured on (30 neurons for the adaptive laws).
LAW_SCENARIOS = {
    'theorem1': 'example1_f_unknown.yaml',
    'theorem2': 'example1_f_g_unknown.yaml',
    'theorem3': 'two_link.yaml',
    'model_free': 'two_link_model_free.yaml',
    'pid': 'example1_pid.yaml',
    'lqr': 'mems_lqr.yaml',
}
#: Step of the floor's weight update: small, so the floor's weights stay bounded.
_FLOOR_STEP = -1e-6

Tick = Tuple[float, float, np.ndarray, np.ndarray]


@dataclass
class TickCost:
    """
    Tick cost of one law and of its floor (times in seconds).

    Attributes
    ----------
    law : str
        Law name.
    scenario : str
        Scenario file the inputs come from.
    neurons : int
        Neurons of each network (0 for the baselines).
    networks : int
        Networks the law evaluates (the floor has as many basis + dot + axpy).
    tick_p50, tick_p99 : float
        Median (over repeats of the per-repeat median) and p99 of one ``step``.
    floor_p50, floor_p99 : float
        The same for the floor (NaN without a network).
    ratio : float
        Median over repeats of tick_p50 / floor_p50 within the repeat.

    """

    law: str
    scenario: str
    neurons: int
    networks: int
    tick_p50: float
    tick_p99: float
    floor_p50: float
    floor_p99: float
    ratio: float


def recorded_ticks(config: Path, ticks: int) -> Tuple[dict, object, List[Tick]]:
    """
    Return a scenario's controller parameters, plant and the inputs of its first ``ticks``.

    Parameters
    ----------
    config : pathlib.Path
        Scenario file.
    ticks : int
        Number of controller periods to record.

    Returns
    -------
    params : dict
        The controller's parameters (to build fresh controllers).
    plant : PlantModel
        The plant.
    inputs : list of tuple
        ``(t, dt, x, reference)`` per tick, as the loop gave them to ``step``.

    """
    scenario = load_scenario(config)
    params = scenario.controller
    period = timebase.period_ns(params['rate_hz'])
    result = run_offline(scenario, duration_s=ticks * period / timebase.NS_PER_S)
    plant = make_plant(scenario.plant)
    controller_input = factory.controller_input(params, plant)
    reference = factory.make_reference(scenario.reference, plant)
    inputs = []
    previous = None
    for k in range(len(result.t)):
        t_ns = k * period
        t = timebase.seconds(t_ns)
        inputs.append((t, timebase.tick_dt(t_ns, previous, period),
                       np.array(controller_input(result.state[k]), dtype=float),
                       reference.sample(t).copy()))
        previous = t_ns
    return params, plant, inputs


def _time_calls(call: Callable, inputs: Sequence[Tick]) -> np.ndarray:
    """Return the duration (s) of ``call(*tick)`` for every tick."""
    clock = time.perf_counter_ns
    durations = np.empty(len(inputs))
    for i, tick in enumerate(inputs):
        start = clock()
        call(*tick)
        durations[i] = clock() - start
    return durations * 1e-9


def networks_of(controller) -> list:
    """
    Return the RBF networks a controller evaluates each tick (none for the baselines).

    The model-free law's regressor takes more than the state (its a and v): it has no floor.
    """
    if hasattr(controller, 'regressor'):
        return []
    if hasattr(controller, 'network_f'):
        return [controller.network_f, controller.network_g]
    if hasattr(controller, 'network'):
        return [controller.network]
    return []


def floor_call(networks: Sequence, weight_columns: int) -> Callable:
    """
    Return the floor of a tick: per network, ``basis``, the output product and the update.

    Parameters
    ----------
    networks : sequence of RBFNetwork
        The law's networks.
    weight_columns : int
        0 for a weight vector (N,), else the columns of the weight matrix (N, n).

    Returns
    -------
    callable
        ``floor(t, dt, x, reference)``; t, dt and the reference are ignored.

    """
    parts = []
    for network in networks:
        shape = (network.n_neurons,) if weight_columns == 0 else (network.n_neurons,
                                                                  weight_columns)
        signal = _FLOOR_STEP if weight_columns == 0 else np.full(weight_columns, _FLOOR_STEP)
        parts.append((network.basis, np.empty(network.n_neurons), np.zeros(shape),
                      np.empty(shape), signal))
    multiply, multiply_outer, add = np.multiply, np.multiply.outer, np.add

    def floor(t: float, dt: float, x: np.ndarray, reference: np.ndarray) -> None:
        for basis, phi, weights, update, signal in parts:
            basis(x, out=phi)
            phi.dot(weights)
            if weight_columns:
                multiply_outer(phi, signal, out=update)
            else:
                multiply(phi, signal, out=update)
            add(weights, update, out=weights)
    return floor


def measure(ticks: int, repeats: int, laws: Sequence[str] = tuple(LAW_SCENARIOS)
            ) -> Dict[str, TickCost]:
    """
    Measure the tick cost of each law and of its floor, side by side.

    Parameters
    ----------
    ticks : int
        Ticks replayed per repeat (from the start of the law's scenario).
    repeats : int
        Repeats; law and floor alternate in each.
    laws : sequence of str
        Laws to measure (keys of `LAW_SCENARIOS`).

    Returns
    -------
    dict
        ``{law: TickCost}``.

    """
    setups = {}
    for law in laws:
        params, plant, inputs = recorded_ticks(CONFIG / LAW_SCENARIOS[law], ticks)
        probe = factory.make_controller(params, plant)
        networks = networks_of(probe)
        columns = plant.n_outputs if law == 'theorem3' else 0
        setups[law] = (params, plant, inputs, networks,
                       floor_call(networks, columns) if networks else None)
    samples = {law: ([], [], [], []) for law in laws}  # tick medians, ticks, floors, floors
    for _ in range(repeats):
        for law, (params, plant, inputs, networks, floor) in setups.items():
            controller = factory.make_controller(params, plant)
            tick = _time_calls(controller.step, inputs)
            samples[law][0].append(np.median(tick))
            samples[law][1].append(tick)
            if floor is not None:
                base = _time_calls(floor, inputs)
                samples[law][2].append(np.median(base))
                samples[law][3].append(base)
    results = {}
    for law, (tick_medians, tick_all, floor_medians, floor_all) in samples.items():
        _, _, _, networks, _ = setups[law]
        if floor_medians:
            floor_p50 = float(np.median(floor_medians))
            floor_p99 = float(np.percentile(np.concatenate(floor_all), 99))
            ratio = float(np.median(np.array(tick_medians) / np.array(floor_medians)))
        else:
            floor_p50 = floor_p99 = ratio = float('nan')
        results[law] = TickCost(
            law=law, scenario=LAW_SCENARIOS[law],
            neurons=networks[0].n_neurons if networks else 0, networks=len(networks),
            tick_p50=float(np.median(tick_medians)),
            tick_p99=float(np.percentile(np.concatenate(tick_all), 99)),
            floor_p50=floor_p50, floor_p99=floor_p99, ratio=ratio)
    return results
