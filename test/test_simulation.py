"""The simulator's loop core without ROS: lockstep and wall-time stepping, the effort watchdog."""

import math

from adaptive_rbf_control import cdr, parameters
from adaptive_rbf_control.guards import ERROR, OK, WARN
from adaptive_rbf_control.timebase import NS_PER_S
import numpy as np
from plant_sims import make_plant, make_simulator
from plant_sims.base import PlantOutOfRange
from plant_sims.simulation import MAX_CATCH_UP, REPUBLISH_S, SimulationLoop, START_WAIT_S
import pytest


PERIOD_NS = 1_000_000
TIMEOUT_NS = 20_000_000


class Outputs:
    """The node's side: every state and /clock published, logs, reports."""

    def __init__(self) -> None:
        self.loop = None
        self.states = []
        self.clocks = []
        self.logs = []
        self.reports = 0

    def publish_state(self) -> None:
        self.states.append(cdr.joint_state(bytes(self.loop.state_out.buffer)))

    def publish_clock(self, t_ns: int) -> None:
        self.clocks.append(t_ns)

    def log(self, severity: str, text: str) -> None:
        self.logs.append((severity, text))

    def report(self) -> None:
        self.reports += 1


class Clock:
    """The node's ROS clock, set by the test."""

    def __init__(self, t_ns: int = 0) -> None:
        self.t_ns = t_ns

    def __call__(self) -> int:
        return self.t_ns


def make_loop(plant='benchmark', now_ns=0, **overrides):
    values = parameters.defaults(parameters.SIMULATOR)
    values.update(overrides)
    outputs, clock = Outputs(), Clock()
    loop = SimulationLoop(values, plant, outputs, clock, now_ns=now_ns)
    outputs.loop = loop
    return loop, outputs, clock


def effort(t_ns, u=(1.0,), names=('u',)):
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return cdr.JointStateSample(sec, nanosec, names, (), (), tuple(u))


def stamp(message):
    return message.sec * NS_PER_S + message.nanosec


# ---------------------------------------------------------------------- lockstep
@pytest.mark.parametrize('subscribers, now_ns, started', [
    (0, 0, False), (1, 0, True), (0, round(START_WAIT_S * NS_PER_S) + 1, True)])
def test_lockstep_starts_once_someone_listens_or_after_the_wait(subscribers, now_ns, started):
    loop, out, _ = make_loop(lockstep=True)
    loop.watch(now_ns, subscribers)
    assert loop.started is started
    assert [stamp(s) for s in out.states] == ([0] if started else [])
    assert out.clocks == ([0] if started else [])


@pytest.mark.parametrize('plant, u', [('benchmark', [(0.5,), (-1.0,), (2.0,)]),
                                      ('two_link', [(1.0, -1.0), (0.0, 2.0), (3.0, 0.5)])])
def test_lockstep_steps_once_per_effort_as_the_simulator_alone(plant, u):
    loop, out, _ = make_loop(plant, lockstep=True, clock_rate_hz=500.0)
    names = make_plant(plant).input_names
    loop.watch(0, 1)
    reference = make_simulator(loop.values, make_plant(plant))
    for k, values in enumerate(u):
        loop.on_effort(effort(k * PERIOD_NS, values, names), 0)
        loop.on_effort(effort(k * PERIOD_NS, (9.0,) * len(names), names), 0)  # sent again
        reference.advance(np.array(values))
        position, velocity = reference.joint_state()
        assert stamp(out.states[-1]) == (k + 1) * PERIOD_NS
        assert out.states[-1].position == tuple(position)  # bit for bit
        assert out.states[-1].velocity == tuple(velocity)
        assert out.states[-1].effort == values  # the effort being applied
    assert len(out.states) == len(u) + 1
    assert out.clocks == [0, 2 * PERIOD_NS]  # every 2 steps, from step 0


def test_lockstep_resends_a_pending_step_and_reports_a_stall():
    loop, out, _ = make_loop(lockstep=True)
    loop.watch(0, 1)
    loop.watch(TIMEOUT_NS + 1, 1)
    assert out.logs == [('warning', 'no effort for step 0 (t = 0.000000 s) for 0.02 s: '
                         'lockstep waits for it')]
    assert out.reports == 1 and len(out.states) == 1
    status = loop.diagnostics(TIMEOUT_NS + 1)
    assert status.level == WARN and status.message.startswith('no effort for 0.020')
    assert status.message.endswith('waiting at step 0')
    republish_ns = round(REPUBLISH_S * NS_PER_S) + 1
    loop.watch(republish_ns, 1)
    assert [stamp(s) for s in out.states] == [0, 0] and out.clocks == [0, 0]
    loop.on_effort(effort(0), republish_ns)
    assert out.logs[-1][1].startswith('effort again after') and out.reports == 2
    assert stamp(out.states[-1]) == PERIOD_NS
    assert loop.diagnostics(republish_ns).level == OK


@pytest.mark.parametrize('message, problem', [
    (effort(0, names=('v',)), "effort names ['v'] are not the inputs ['u']"),
    (effort(0, u=(1.0, 2.0)), 'effort must have 1 values'),
    (effort(0, u=(math.inf,)), 'NaN or Inf')])
def test_refused_efforts_are_counted_logged_once_a_second_and_not_applied(message, problem):
    loop, out, _ = make_loop(lockstep=True)
    loop.watch(0, 1)
    for now_ns in (0, NS_PER_S // 2, NS_PER_S):
        loop.on_effort(message, now_ns)
    assert len(out.states) == 1 and loop.rejected_efforts == 3
    assert [severity for severity, _ in out.logs] == ['error', 'error']
    assert problem in out.logs[0][1] and out.logs[1][1].endswith('(3 so far)')
    entries = dict(loop.diagnostics(NS_PER_S).entries)
    assert entries['rejected_efforts'] == '3' and problem in entries['last_rejection']


def test_leaving_the_valid_region_stops_the_simulation():
    loop, out, _ = make_loop(lockstep=True)
    loop.watch(0, 1)

    def advance(effort):
        raise PlantOutOfRange('x = 1e9 beyond the model')

    loop.simulator.advance = advance
    loop.on_effort(effort(0), 0)
    assert loop.failed and out.logs == [('error', 'simulation stopped: x = 1e9 beyond the '
                                                  'model')]
    loop.watch(NS_PER_S, 1)
    loop.on_effort(effort(0), NS_PER_S)
    assert len(out.states) == 1
    status = loop.diagnostics(NS_PER_S)
    assert (status.level, status.message) == (ERROR, 'stopped: the plant left its valid region')


# ---------------------------------------------------------------------- wall time
def test_wall_time_rests_until_the_first_effort_then_steps_each_period():
    loop, out, clock = make_loop()

    def at(now_ns):  # the ROS clock runs 8 periods ahead of the monotonic one
        clock.t_ns = now_ns + 8 * PERIOD_NS
        return now_ns

    loop.on_wall_tick(at(-PERIOD_NS))
    assert [stamp(s) for s in out.states] == [7 * PERIOD_NS] and loop.simulator.step_index == 0
    assert loop.diagnostics(0).message == 'waiting for the controller'
    loop.on_effort(effort(7 * PERIOD_NS, (0.5,)), at(0))
    loop.on_wall_tick(at(PERIOD_NS))  # t = 0 half a period before: nothing due yet
    assert loop.simulator.step_index == 0
    state_ns = stamp(out.states[-1])
    assert state_ns == 9 * PERIOD_NS - PERIOD_NS // 2  # the instant of t_0, on the clock
    loop.on_wall_tick(at(2 * PERIOD_NS))  # the latest state's effort is not in: wait
    assert len(out.states) == 2
    loop.on_effort(effort(state_ns, (1.0,)), at(2 * PERIOD_NS + 100))  # in: step at once
    assert loop.simulator.step_index == 1 and out.states[-1].effort == (1.0,)
    assert stamp(out.states[-1]) == state_ns + PERIOD_NS
    loop.on_wall_tick(at(3 * PERIOD_NS))  # waiting again, then the deadline: a late effort
    loop.on_wall_tick(at(4 * PERIOD_NS))
    assert loop.late_efforts == 1 and loop.simulator.step_index == 3
    assert out.states[-1].effort == (1.0,)  # the latest there is
    assert loop.summary() == '2 of 3 periods integrated with the effort of their own state; ' \
        '1 late_efforts'


def test_wall_time_catches_up_at_most_max_catch_up_periods():
    loop, out, _ = make_loop()
    loop.on_effort(effort(0), 0)
    loop.on_wall_tick(0)
    loop.on_effort(effort(stamp(out.states[-1])), 0)
    loop.on_wall_tick(100 * PERIOD_NS)
    assert loop.simulator.step_index == MAX_CATCH_UP


@pytest.mark.parametrize('safe_effort, integrated', [('zero', [0.0]), ('hold', [0.75])])
def test_wall_time_watchdog_integrates_the_safe_effort(safe_effort, integrated):
    loop, out, clock = make_loop(safe_effort=safe_effort)
    loop.on_effort(effort(0, (0.75,)), 0)
    loop.on_wall_tick(0)
    ticks_ns = range(PERIOD_NS, TIMEOUT_NS + 3 * PERIOD_NS, PERIOD_NS)
    for now_ns in ticks_ns:  # no effort comes: a late effort each other tick, then the trip
        clock.t_ns = now_ns
        loop.on_wall_tick(now_ns)
    assert out.logs == [('warning', 'no effort for 0.02 s: integrating %s effort %s until one '
                         'comes' % ('the last' if safe_effort == 'hold' else 'zero',
                                    integrated))]
    assert out.states[-1].effort == tuple(integrated) and out.reports == 1
    # Tripped at 21 ms: the periods due from then on are the safe ones, integrated at once.
    assert loop.simulator.step_index == 22 and loop.safe_periods == 3
    clock.t_ns = TIMEOUT_NS + 3 * PERIOD_NS
    loop.on_wall_tick(clock.t_ns)  # each period at once, no waiting for an effort
    assert loop.simulator.step_index == 23 and loop.safe_periods == 4
    status = loop.diagnostics(TIMEOUT_NS + 3 * PERIOD_NS)
    assert status.level == ERROR
    assert status.message.endswith('integrating the safe effort (%s)' % safe_effort)
    loop.on_effort(effort(stamp(out.states[-1]), (0.25,)), TIMEOUT_NS + 4 * PERIOD_NS)
    assert out.logs[-1][0] == 'info' and 'effort again after' in out.logs[-1][1]
    clock.t_ns = TIMEOUT_NS + 4 * PERIOD_NS
    loop.on_wall_tick(clock.t_ns)
    assert out.states[-1].effort == (0.25,) and loop.safe_periods == 4
    entries = dict(loop.diagnostics(TIMEOUT_NS + 4 * PERIOD_NS).entries)
    assert (entries['mode'], entries['effort_timeouts'], entries['safe_periods']) == (
        'wall', '1', '4')


def test_stamps_never_go_back():
    loop, out, clock = make_loop()
    clock.t_ns = 10 * PERIOD_NS
    loop.on_wall_tick(0)
    loop.on_effort(effort(10 * PERIOD_NS), 0)
    clock.t_ns = 10 * PERIOD_NS + 1000
    loop.on_wall_tick(0)  # t_0 lies half a period before: earlier than the state at rest
    assert [stamp(s) for s in out.states] == [10 * PERIOD_NS] * 2
