"""The simulator's loop core without ROS: lockstep, wall time, effort watchdog, own stalls."""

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
STALL_NS = 50_000_000  # a stall of the simulator's own, as measured under parameter calls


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
        '1 late_efforts (the controller late), 0 effort_timeouts (the controller absent), ' \
        '1 own_stalls (the simulator late; longest tick interval 2.0 ms)'  # no tick at 0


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


# ---------------------------------------------------------------------- wall time: own stalls
def answered_loop(ticks, u=(0.75,), **overrides):
    """
    Return a wall-time loop whose controller answered each state at once, then went quiet.

    Parameters
    ----------
    ticks : int
        Ticks 0 to ``ticks`` ms are made; the states of the first ``ticks`` are answered with
        ``u`` 0.1 µs after they are out, the last one's is not (yet).
    u : tuple of float
        The effort.
    **overrides
        Simulator parameters.

    Returns
    -------
    tuple
        The loop, its outputs and its ROS clock, as `make_loop` returns them.

    """
    loop, out, clock = make_loop(**overrides)
    loop.on_effort(effort(0, u), 0)
    for k in range(ticks + 1):
        clock.t_ns = k * PERIOD_NS
        loop.on_wall_tick(clock.t_ns)
        if k < ticks:
            loop.on_effort(effort(stamp(out.states[-1]), u), clock.t_ns + 100)
    return loop, out, clock


@pytest.mark.parametrize('delivered', ['after the tick', 'before the tick',
                                       'after the tick, the simulator waiting'])
def test_an_own_stall_integrates_the_held_effort_without_tripping(delivered):
    """
    A 50 ms stall of the simulator's own is integrated with the effort last received.

    The effort of the state published just before the stall is read only after it (it waited
    in DDS): right after the tick that wakes the simulator, right before it, or right after it
    while the simulator was already waiting for that effort when it stalled. No trip, no late
    effort: the catch-up periods are integrated with that effort, bit for bit.
    """
    ticks = 10
    loop, out, clock = answered_loop(ticks)
    last_ns = ticks * PERIOD_NS
    if delivered.endswith('waiting'):
        last_ns += PERIOD_NS
        loop.on_wall_tick(last_ns)  # the effort is not in: it waits
        assert len(out.states) == ticks + 1
    pending = effort(stamp(out.states[-1]), (0.5,))
    wake_ns = last_ns + STALL_NS
    clock.t_ns = wake_ns
    if delivered == 'before the tick':
        loop.on_effort(pending, wake_ns)
        loop.on_wall_tick(wake_ns + 100)
    else:
        loop.on_wall_tick(wake_ns)
        loop.on_effort(pending, wake_ns + 100)
    reference = make_simulator(loop.values, make_plant('benchmark'))
    for u in [0.75] * ticks + [0.5] * MAX_CATCH_UP:
        reference.advance(np.array([u]))
    assert loop.simulator.step_index == ticks + MAX_CATCH_UP
    assert out.states[-1].position == tuple(reference.joint_state()[0])
    assert out.states[-1].effort == (0.5,)
    assert not loop.watchdog.tripped and out.logs == [] and out.reports == 0
    entries = dict(loop.diagnostics(wake_ns + 100).entries)
    assert (entries['own_stalls'], entries['effort_timeouts'], entries['safe_periods'],
            entries['late_efforts']) == ('1', '0', '0', '0')
    assert float(entries['max_tick_interval_s']) >= STALL_NS / NS_PER_S
    assert loop.diagnostics(wake_ns + 100).level == OK


@pytest.mark.parametrize('stall_ns', [0, STALL_NS])
@pytest.mark.parametrize('safe_effort, integrated', [('zero', 0.0), ('hold', 0.75)])
def test_a_silent_controller_trips_after_the_timeout_of_awake_time(stall_ns, safe_effort,
                                                                   integrated):
    """
    A controller that stops answering trips the watchdog after the same ticks, stall or not.

    After the last effort the simulator ticks every period, or stalls 50 ms first and then
    does: of the stall only one period counts as silence, so the trip comes on the same tick
    counted from the last effort, and from it on the safe effort is integrated.
    """
    ticks = 10
    loop, out, clock = answered_loop(ticks, safe_effort=safe_effort)
    now_ns = ticks * PERIOD_NS + (stall_ns or PERIOD_NS)
    for awake_ticks in range(1, 100):
        clock.t_ns = now_ns
        loop.on_wall_tick(now_ns)
        if loop.watchdog.tripped:
            break
        now_ns += PERIOD_NS
    assert awake_ticks == TIMEOUT_NS // PERIOD_NS
    assert {state.effort for state in out.states[:-1]} == {(0.75,)}  # the stall's periods too
    assert out.logs[-1][0] == 'warning' and out.logs[-1][1].startswith('no effort for 0.02 s')
    assert out.states[-1].effort == (integrated,) and loop.safe_periods >= 1
    entries = dict(loop.diagnostics(now_ns).entries)
    assert (entries['own_stalls'], entries['effort_timeouts']) == (
        '1' if stall_ns else '0', '1')
    assert int(entries['late_efforts']) > 0
    assert loop.diagnostics(now_ns).level == ERROR
    assert loop.summary().endswith('1 effort_timeouts (the controller absent), %d own_stalls '
                                   '(the simulator late; longest tick interval %.1f ms)' % (
                                       1 if stall_ns else 0,
                                       (stall_ns or PERIOD_NS) / 1e6))


@pytest.mark.parametrize('interval_ns, stalls', [(3 * PERIOD_NS // 2, 0),
                                                 (3 * PERIOD_NS // 2 + 1, 1)])
def test_an_own_stall_is_a_tick_more_than_half_a_period_late(interval_ns, stalls):
    """A tick interval over 1.5 periods is an own stall (the rule of `TickClock`), not less."""
    loop, out, _ = answered_loop(3)
    loop.on_effort(effort(stamp(out.states[-1])), 3 * PERIOD_NS + 100)
    loop.on_wall_tick(3 * PERIOD_NS + interval_ns)
    entries = dict(loop.diagnostics(3 * PERIOD_NS + interval_ns).entries)
    assert entries['own_stalls'] == str(stalls)
    assert entries['max_tick_interval_s'] == '%.6f' % (interval_ns / NS_PER_S)
    assert loop.simulator.step_index == 5 and loop.late_efforts == 0


def test_lockstep_measures_no_own_stall():
    """Lockstep has no wall ticks: its diagnostics say no own stall, however late a watch."""
    loop, _, _ = make_loop(lockstep=True)
    loop.watch(0, 1)
    loop.watch(STALL_NS, 1)
    loop.on_effort(effort(0), STALL_NS)
    entries = dict(loop.diagnostics(STALL_NS).entries)
    assert (entries['own_stalls'], entries['max_tick_interval_s']) == ('0', '0.000000')
    assert loop.summary() is None


# ------------------------------------------------------------------ a ros2_control robot stand-in
def test_published_joints_are_a_joint_state_broadcasters():
    """The arm's joints shuffled among another, one effort per joint, the applied on its own."""
    loop, out, clock = make_loop('two_link', published_joints=['gripper', 'joint2', 'joint1'],
                                 command_interface='float64_multi_array')
    loop.on_wall_tick(0)
    loop.on_command((3.0, -4.0), PERIOD_NS // 2)
    loop.on_wall_tick(PERIOD_NS)
    position, velocity = loop.simulator.joint_state()
    latest = out.states[-1]
    assert latest.name == ('gripper', 'joint2', 'joint1')
    assert latest.position == (0.0, position[1], position[0])
    assert latest.velocity == (0.0, velocity[1], velocity[0])
    assert latest.effort == (0.0, -4.0, 3.0)


def test_a_command_of_the_wrong_length_is_refused_and_counted():
    loop, out, _ = make_loop('two_link', command_interface='float64_multi_array')
    loop.on_wall_tick(0)
    loop.on_command((1.0, 2.0, 3.0), PERIOD_NS // 2)
    loop.on_command((math.nan, 2.0), PERIOD_NS // 2)
    assert loop.rejected_efforts == 2 and not loop.latest.any()
    assert 'effort must have 2 values (got 3)' in out.logs[0][1]


@pytest.mark.parametrize('overrides, message', [
    ({'command_interface': 'float64_multi_array', 'lockstep': True}, 'use lockstep false'),
    ({'published_joints': ['joint1', 'gripper']}, 'must name each joint of two_link'),
    ({'published_joints': ['joint1', 'joint2', 'joint1']}, 'once'),
])
def test_a_robot_interface_that_cannot_work_is_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_loop('two_link', **overrides)
