"""The controller's loop core without ROS: references and holds, ticks, watchdog, gains."""

import math
from pathlib import Path

from adaptive_rbf_control import cdr, factory, parameters
from adaptive_rbf_control.config import load_scenario
from adaptive_rbf_control.loop import (ControllerLoop, EFFORT_INTERNAL, ERROR, GainSwap,
                                       LOOP_INTERNALS, OK, ReferenceHold, SafeEffort,
                                       SetPointBlend, TaylorShift, TickClock, WARN)
from adaptive_rbf_control.timebase import NS_PER_S
import numpy as np
import pytest


PERIOD_NS = 1_000_000  # 1 kHz, the default rate
TIMEOUT_NS = 20_000_000  # state_timeout_s 0.02


class Outputs:
    """The node's side of the loop: every effort and internals published, logs, reports."""

    def __init__(self) -> None:
        self.loop = None
        self.efforts = []
        self.internals = []
        self.logs = []
        self.reports = 0

    def publish_effort(self) -> None:
        self.efforts.append(cdr.joint_state(bytes(self.loop.effort_out.buffer)))

    def publish_internals(self) -> None:
        self.internals.append(cdr.joint_state(bytes(self.loop.internals_out.buffer)))

    def log(self, severity: str, text: str) -> None:
        self.logs.append((severity, text))

    def report(self) -> None:
        self.reports += 1


def make_loop(sim_time=False, now_ns=0, **overrides):
    law = overrides.get('law', 'theorem2')
    values = parameters.defaults(parameters.law_table(law))
    values.update(overrides)
    outputs = Outputs()
    loop = ControllerLoop(values, sim_time, outputs, now_ns=now_ns)
    outputs.loop = loop
    return loop, outputs


def state(t_ns, x=0.1, v=0.0, names=('x',)):
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return cdr.JointStateSample(sec, nanosec, names, (x,) * len(names), (v,) * len(names), ())


def point(y=0.2, dy=0.0, ddy=0.0):
    return ((y,), (dy,), (ddy,), ())


def reference(t_ns, *points, step_ns=PERIOD_NS):
    points = points or (point(),)
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return cdr.TrajectorySample(sec, nanosec, ('x',), points,
                                tuple(k * step_ns for k in range(len(points))))


def internal(outputs, name, index=-1):
    message = outputs.internals[index]
    return message.position[message.name.index(name)]


class Spy:
    """A controller standing in for the law, recording the calls it gets."""

    def __init__(self, controller, fail=False):
        self._controller = controller
        self.calls = []
        self.fail = fail

    def __getattr__(self, name):
        return getattr(self._controller, name)

    def set_gains(self, gains):
        self.calls.append('set_gains')
        self._controller.set_gains(gains)

    def reset(self):
        self.calls.append('reset')
        self._controller.reset()

    def step(self, *args):
        self.calls.append('step')
        if self.fail:
            raise ValueError('g(x) = 0')
        return self._controller.step(*args)


class Recorded:
    """A controller that only records set_gains and reset."""

    def __init__(self):
        self.calls = []

    def set_gains(self, value):
        self.calls.append('set_gains')

    def reset(self):
        self.calls.append('reset')


# ---------------------------------------------------------------------- Taylor shift
@pytest.mark.parametrize('order', [0, 1, 2, 3])
@pytest.mark.parametrize('shift_ns', [0, 250_000, -400_000, 3_000_000])
def test_taylor_shift_is_exact_for_a_polynomial_of_the_order(order, shift_ns):
    coefficients = [0.3, -1.2, 2.5, 0.7][:order + 1]  # y(t) = sum c_j t^j

    def derivative(k, t):
        return sum(c * math.factorial(j) / math.factorial(j - k) * t ** (j - k)
                   for j, c in enumerate(coefficients) if j >= k)

    t0 = 0.2
    fields = tuple((derivative(k, t0),) if k <= order else () for k in range(4))
    moved = TaylorShift(1).array(fields, shift_ns)
    assert moved.shape == (1, order + 1)
    expected = [derivative(k, t0 + shift_ns / NS_PER_S) for k in range(order + 1)]
    np.testing.assert_allclose(moved[0], expected, rtol=1e-12, atol=1e-12)
    if shift_ns == 0:
        assert moved[0].tolist() == [f[0] for f in fields[:order + 1]]  # copied as is


# ---------------------------------------------------------------------- reference hold
def test_references_are_held_by_instant_and_dropped_once_passed():
    hold = ReferenceHold(TaylorShift(1), by_instant=True)
    first = hold.add(10, (0, 5, 10), (point(1.0), point(2.0), point(3.0)))
    assert first == 10 and hold.point == point(1.0) and hold.point_ns == 10
    assert list(hold.held) == [10, 15, 20]
    assert hold.held[15].tolist() == [[2.0, 0.0, 0.0]]
    # Sent again (the simulator re-sent a step): points held or passed are kept as they were.
    hold.add(15, (0, 5, 10), (point(9.0), point(9.0), point(4.0)))
    assert list(hold.held) == [10, 15, 20, 25]
    assert hold.held[15].tolist() == [[2.0, 0.0, 0.0]]
    assert hold.drop_before(20) is True
    assert list(hold.held) == [20, 25]
    assert hold.drop_before(22) is False
    hold.clear()
    assert hold.held == {} and hold.point is None and hold.point_ns == -1
    hold.add(0, (0,), (point(5.0),))  # after clear, any instant again
    assert list(hold.held) == [0]


@pytest.mark.parametrize('by_instant, max_points, kept', [(True, 2, [20, 30]),
                                                          (False, 2, [])])
def test_reference_hold_keeps_at_most_max_points(by_instant, max_points, kept):
    hold = ReferenceHold(TaylorShift(1), by_instant=by_instant, max_points=max_points)
    hold.add(10, (0, 10, 20), (point(), point(), point()))
    assert list(hold.held) == kept


def test_latest_point_moved_to_the_states_instant():
    hold = ReferenceHold(TaylorShift(1), by_instant=False)
    hold.add(1_000_000, (0,), (point(1.0, 2.0, 4.0),))
    moved = hold.moved_to(1_500_000)  # 0.5 ms later
    np.testing.assert_allclose(moved[0], [1.0 + 2.0 * 5e-4 + 4.0 * 5e-4 ** 2 / 2,
                                          2.0 + 4.0 * 5e-4, 4.0])


def test_wall_time_follows_the_latest_messages_point_for_the_instant():
    """A message of several samples: the one at or before the instant, moved to it."""
    hold = ReferenceHold(TaylorShift(1), by_instant=False)
    hold.add(1_000_000, (0, 1_000_000, 2_000_000),
             (point(1.0, 2.0), point(2.0, 4.0), point(3.0, 8.0)))
    assert (hold.point_ns, hold.last_ns, hold.last_point) == (1_000_000, 3_000_000,
                                                              point(3.0, 8.0))
    for t_ns, (y, dy, from_ns) in {2_500_000: (2.0, 4.0, 2_000_000),
                                   2_000_000: (2.0, 4.0, 2_000_000),
                                   500_000: (1.0, 2.0, 1_000_000),  # before: the first
                                   5_000_000: (3.0, 8.0, 3_000_000)}.items():
        np.testing.assert_allclose(hold.moved_to(t_ns)[0], [y + dy * (t_ns - from_ns) / NS_PER_S,
                                                            dy, 0.0], rtol=0, atol=1e-15)
    assert hold.covers(3_000_000) and not hold.covers(3_000_001)
    assert hold.held == {}
    # The next message replaces it, a one-point message too.
    hold.add(4_000_000, (0,), (point(7.0),))
    assert hold.moved_to(2_000_000)[0].tolist() == [7.0, 0.0, 0.0]
    assert hold.covers(4_000_000) and not hold.covers(4_000_001)
    hold.clear()
    assert not hold.covers(0) and hold.last_ns == -1


# ---------------------------------------------------------------------- tick clock
@pytest.mark.parametrize('interval, missed, late', [
    (1.0, 0, 0), (1.4, 0, 0), (1.5, 1, 0), (1.6, 1, 1), (2.0, 1, 1), (3.0, 2, 1),
    (0.5, 0, 0)])
def test_tick_clock_counts_missed_and_late_ticks(interval, missed, late):
    clock = TickClock(PERIOD_NS)
    assert clock.tick(5 * PERIOD_NS) == PERIOD_NS / NS_PER_S  # first: the nominal dt
    t_ns = 5 * PERIOD_NS + round(interval * PERIOD_NS)
    assert clock.tick(t_ns) == round(interval * PERIOD_NS) / NS_PER_S
    assert (clock.ticks, clock.missed, clock.late) == (2, missed, late)
    clock.restart()
    assert clock.tick(t_ns + 10 * PERIOD_NS) == PERIOD_NS / NS_PER_S
    assert (clock.ticks, clock.missed, clock.late) == (3, missed, late)


# ---------------------------------------------------------------------- safe effort
@pytest.mark.parametrize('low, high, zero', [([-1.0], [1.0], [0.0]), ([0.5], [2.0], [0.5]),
                                             ([-3.0], [-1.0], [-1.0]),
                                             ([-1.0, 0.2], [1.0, 1.0], [0.0, 0.2])])
@pytest.mark.parametrize('hold', [False, True])
def test_safe_effort_is_zero_within_the_limits_or_the_last_one(low, high, zero, hold):
    safe = SafeEffort(np.array(low), np.array(high), hold)
    assert safe.effort.tolist() == zero  # hold before any effort: zero
    safe.record(np.full(len(low), 5.0))
    assert safe.effort.tolist() == ([5.0] * len(low) if hold else zero)
    safe.limit(np.full(len(low), -2.0), np.full(len(low), 2.0))
    assert safe.effort.tolist() == ([2.0] * len(low) if hold else [0.0] * len(low))


# ---------------------------------------------------------------------- gain swap
@pytest.mark.parametrize('gains, reset, calls', [(None, True, ['reset']),
                                                 ('g', False, ['set_gains']),
                                                 ('g', True, ['set_gains', 'reset'])])
def test_gain_swap_installs_what_waits_all_at_once(gains, reset, calls):
    swap, controller = GainSwap(), Recorded()
    assert not swap.due
    if gains is not None:
        swap.propose(gains)
    if reset:
        swap.request_reset()
    assert swap.due
    assert swap.apply(controller) is (gains is not None)
    assert controller.calls == calls and not swap.due
    swap.apply(controller)
    assert controller.calls == calls  # nothing twice


# ---------------------------------------------------------------------- the loop
def test_internals_names_and_order():
    loop, _ = make_loop()
    n = len(loop.controller.internal_names)
    assert loop.internal_names[n:] == LOOP_INTERNALS + (EFFORT_INTERNAL % 'u',)


@pytest.mark.parametrize('reference_first', [False, True])
def test_lockstep_tick_uses_the_reference_held_for_the_states_instant(reference_first):
    loop, out = make_loop(sim_time=True, trigger='state')
    t_ns = 3 * PERIOD_NS
    messages = [lambda: loop.on_state(state(t_ns), t_ns, 0),
                lambda: loop.on_reference(reference(t_ns - PERIOD_NS, point(0.5), point(0.2),
                                                    point(0.9)), t_ns, 0)]
    for deliver in (messages[::-1] if reference_first else messages):
        deliver()
    assert len(out.efforts) == 1 and len(out.internals) == 1
    assert (out.efforts[0].sec, out.efforts[0].nanosec) == (0, t_ns)
    assert internal(out, 'e') == pytest.approx(0.2 - 0.1)  # e = y_d - y at t_ns: not 0.5
    assert internal(out, 'dt') == PERIOD_NS / NS_PER_S
    assert internal(out, EFFORT_INTERNAL % 'u') == out.efforts[0].effort[0]
    # The simulator sends the step again: the same effort, not computed twice.
    loop.on_state(state(t_ns), t_ns, 0)
    assert len(out.internals) == 1 and out.efforts[1] == out.efforts[0]


def test_wall_time_reference_is_moved_to_the_states_instant():
    loop, out = make_loop(trigger='state')
    loop.on_reference(reference(1_000_000, point(0.2, 10.0)), 2_000_000, 0)
    loop.on_state(state(1_500_000), 2_000_000, 0)
    assert internal(out, 'e') == pytest.approx(0.2 + 10.0 * 5e-4 - 0.1)


def test_wall_time_state_waits_for_a_reference_not_older_than_it():
    loop, out = make_loop(trigger='state')
    loop.on_state(state(2_000_000), 2_000_000, 0)
    assert out.efforts == []
    loop.on_reference(reference(1_000_000), 2_000_000, 0)  # older: no tick on the reference
    assert out.efforts == []
    loop.on_reference(reference(2_000_000), 2_000_000, 0)
    assert len(out.efforts) == 1


def run_timer(loop, out, ticks, start_ns=0, now_ns=None):
    """Feed state and reference, then tick the timer, every period; return the last time."""
    t_ns = start_ns
    for _ in range(ticks):
        loop.on_state(state(t_ns), t_ns, t_ns if now_ns is None else now_ns)
        loop.on_reference(reference(t_ns), t_ns, t_ns if now_ns is None else now_ns)
        loop.on_timer(t_ns, t_ns if now_ns is None else now_ns)
        t_ns += PERIOD_NS
    return t_ns


def test_timer_ticks_count_dt_and_missed_ticks():
    loop, out = make_loop()
    t_ns = run_timer(loop, out, 3)
    loop.on_timer(t_ns + 2 * PERIOD_NS, t_ns)  # two periods late: 2 missed, 1 late
    assert [internal(out, 'dt', k) for k in range(4)] == [1e-3, 1e-3, 1e-3, 3e-3]
    assert (internal(out, 'missed_ticks'), internal(out, 'late_ticks')) == (2.0, 1.0)


@pytest.mark.parametrize('safe_effort', ['zero', 'hold'])
def test_watchdog_trip_publishes_the_safe_effort_and_forgets_the_time_base(safe_effort):
    loop, out = make_loop(safe_effort=safe_effort, effort_min=[-0.5], effort_max=[0.5])
    late_ns = run_timer(loop, out, 5)
    while True:  # the loop ticks on; nothing comes for longer than the timeout
        ticks = len(out.internals)
        loop.on_timer(late_ns, late_ns)
        if loop.watch_inputs.stale():
            break
        late_ns += PERIOD_NS
    assert late_ns == 4 * PERIOD_NS + TIMEOUT_NS + PERIOD_NS
    computed = out.efforts[-2].effort
    assert len(out.internals) == ticks  # no tick computed: adaptation frozen
    expected = computed if safe_effort == 'hold' else (0.0,)
    assert out.efforts[-1].effort == expected
    assert abs(expected[0]) <= 0.5
    assert [severity for severity, _ in out.logs] == ['warning', 'warning']
    assert 'no valid state for 0.02 s: publishing the safe effort (%s)' % safe_effort in (
        out.logs[0][1])
    assert out.reports == 2
    assert loop.references.point is None and loop.references.held == {}
    status = loop.diagnostics(late_ns, late_ns)
    assert status.level == ERROR
    assert status.message.startswith('no valid state or reference for 0.02')
    assert status.message.endswith('safe effort (%s), adaptation frozen' % safe_effort)
    loop.on_timer(late_ns + PERIOD_NS, late_ns + PERIOD_NS)  # still stale: safe effort again
    assert out.efforts[-1].effort == expected and len(out.internals) == ticks
    # Valid input again, even stamped before the last one (a restarted simulator): resumes
    # at once, with the nominal dt.
    again_ns = late_ns + 2 * PERIOD_NS
    loop.on_state(state(0), 0, again_ns)
    loop.on_reference(reference(0), 0, again_ns)
    resumed = [text.split(' again')[0] for _, text in out.logs[2:]]
    assert resumed == ['valid state', 'valid reference']
    assert out.reports == 4
    loop.on_timer(again_ns, again_ns)
    assert len(out.internals) == ticks + 1 and internal(out, 'dt') == PERIOD_NS / NS_PER_S
    assert loop.diagnostics(again_ns, again_ns).level == OK
    entries = dict(loop.diagnostics(again_ns, again_ns).entries)
    assert (entries['state_timeouts'], entries['reference_timeouts']) == ('1', '1')


def test_no_safe_effort_before_the_first_tick_nor_in_simulated_time():
    loop, out = make_loop()
    loop.on_state(state(0), 0, 0)  # a state, but no reference: no tick yet
    loop.watch(TIMEOUT_NS + 1)
    assert out.efforts == [] and 'no effort computed yet' in out.logs[0][1]
    assert not loop.hold.armed
    entries = dict(loop.diagnostics(TIMEOUT_NS + 1, 0).entries)
    assert entries['state_timeouts'] == '0'  # a wait before the first tick, not an episode
    loop, out = make_loop(sim_time=True, trigger='state')
    loop.on_state(state(0), 0, 0)
    loop.on_reference(reference(0), 0, 0)
    assert len(out.efforts) == 1
    loop.watch(TIMEOUT_NS + 1)
    assert len(out.efforts) == 1 and 'simulated time' in out.logs[0][1]
    status = loop.diagnostics(TIMEOUT_NS + 1, 0)
    assert status.level == WARN and status.message.endswith(': waiting')
    # The step computed is remembered across the trip: sent again, answered, not computed.
    loop.on_state(state(0), 0, TIMEOUT_NS + 2)
    assert len(out.efforts) == 2 and len(out.internals) == 1


def test_gains_are_swapped_all_together_at_the_next_tick():
    loop, out = make_loop()
    spy = loop.controller = Spy(loop.controller)
    t_ns = run_timer(loop, out, 1)
    assert loop.set_parameters([('kv', 30.0), ('lambda', [3.0]), ('not_mine', 1)]) is None
    assert loop.set_parameters([('G', 2.0)]) is None
    assert spy.calls == ['step'] and loop.values['kv'] == 30.0
    assert loop.request_reset() == 'the initial weights are restored at the next tick'
    run_timer(loop, out, 2, start_ns=t_ns)
    assert spy.calls == ['step', 'set_gains', 'reset', 'step', 'step']
    gains = spy._controller.gains
    assert (gains.kv, list(gains.lambdas)) == (30.0, [3.0])


@pytest.mark.parametrize('law, change, reason', [
    ('theorem2', ('kv', -1.0), 'kv'), ('theorem2', ('kv', 1), 'kv'),
    ('theorem2', ('F', 0.0), 'F'),
    ('lqr', ('effort_max', [5.0]), 'law lqr designs its gain once')])
def test_a_rejected_change_leaves_everything_as_it_was(law, change, reason):
    loop, out = make_loop(law=law)
    values = dict(loop.values)
    message = loop.set_parameters([('lambda', [3.0]), change])
    assert message is not None and reason in message
    assert loop.values == values and not loop.swap.due


def test_a_change_of_effort_limits_moves_the_safe_effort_at_the_next_tick():
    loop, out = make_loop(effort_min=[-1.0], effort_max=[1.0])
    assert loop.set_parameters([('effort_min', [0.5]), ('effort_max', [2.0])]) is None
    assert loop.safe.effort.tolist() == [0.0]
    run_timer(loop, out, 1)
    assert loop.safe.effort.tolist() == [0.5]


def test_a_refused_tick_sends_the_safe_effort_and_counts():
    loop, out = make_loop()
    loop.controller = Spy(loop.controller, fail=True)
    run_timer(loop, out, 2)
    assert out.efforts[-1].effort == (0.0,)
    assert math.isnan(internal(out, 'e'))
    assert out.logs == [('warning', 'tick refused, safe effort sent: g(x) = 0 '
                         '(1 refused so far)')]  # the second, within 1 s, not logged
    status = loop.diagnostics(2 * PERIOD_NS, 2 * PERIOD_NS)
    assert (status.level, status.message) == (ERROR, '2 ticks refused (non-finite or '
                                                     'malformed input)')


@pytest.mark.parametrize('message, problem', [
    (state(0, names=('y',)), "state has no joint 'x' (names ['y']; the joints are ['x'])"),
    (state(0, x=math.nan), 'NaN'),
    (state(NS_PER_S), 'ahead of the clock')])
def test_refused_states_are_counted_logged_once_a_second_and_dropped(message, problem):
    loop, out = make_loop()
    for now_ns in (0, NS_PER_S // 2, NS_PER_S):
        loop.on_state(message, 0, now_ns)
    assert loop.state is None and loop.rejected_messages == {'state': 3, 'reference': 0}
    assert len(out.logs) == 2 and problem in out.logs[0][1]
    assert out.logs[1][1].endswith('(3 refused so far)')
    status = loop.diagnostics(NS_PER_S, 0, periodic=False)  # leaves the window open
    assert status.level == WARN and status.message == 'waiting for state and reference'
    run_timer(loop, out, 1, start_ns=0, now_ns=NS_PER_S)
    assert internal(out, 'rejected_messages') == 3.0
    status = loop.diagnostics(NS_PER_S, 0)
    assert status.level == WARN and status.message.startswith('3 messages refused (last: state')
    assert loop.diagnostics(NS_PER_S, 0).level == OK  # the window closed


def test_a_stamp_going_back_is_refused():
    loop, out = make_loop()
    loop.on_state(state(5), 10, 0)
    loop.on_state(state(4), 10, 0)
    assert loop.state_ns == 5 and 'before the previous message' in loop.last_rejection


@pytest.mark.parametrize('feed, message', [((), 'waiting for state and reference'),
                                           (('state',), 'waiting for reference'),
                                           (('reference',), 'waiting for state'),
                                           (('state', 'reference'), 'running')])
def test_diagnostics_waiting_for_inputs(feed, message):
    loop, out = make_loop()
    if 'state' in feed:
        loop.on_state(state(0), 0, 0)
    if 'reference' in feed:
        loop.on_reference(reference(0), 0, 0)
    status = loop.diagnostics(0, 0)
    assert status.message == message and status.level == (OK if len(feed) == 2 else WARN)


def test_diagnostics_entries_and_the_rate_window():
    loop, out = make_loop()
    run_timer(loop, out, 10)
    loop.on_timer(12 * PERIOD_NS, 0)
    status = loop.diagnostics(NS_PER_S // 2, 10 * PERIOD_NS)
    assert (status.level, status.message) == (WARN, '2 ticks missed')
    entries = dict(status.entries)
    assert list(entries)[:21] == [
        'law', 'plant', 'trigger', 'time', 'rate_hz', 'nominal_rate_hz', 'ticks',
        'missed_ticks', 'late_ticks', 'own_stalls', 'rejected_ticks', 'rejected_states',
        'rejected_references', 'last_rejection', 'state_timeouts', 'reference_timeouts',
        'since_state_s', 'since_reference_s', 'state_age_s', 'compute_time_mean_s',
        'compute_time_max_s']
    assert (entries['law'], entries['time'], entries['rate_hz'], entries['ticks']) == (
        'theorem2', 'wall', '22.0', '11')
    assert entries['state_age_s'] == '0.001000' and entries['kv'] == '20.0'
    assert set(list(entries)[21:]) == {
        name for name, spec in loop.specs.items() if not spec.read_only}
    assert all(isinstance(value, str) for value in entries.values())
    status = loop.diagnostics(NS_PER_S, 10 * PERIOD_NS)
    assert status.level == OK and dict(status.entries)['rate_hz'] == '0.0'


# ---------------------------------------------------------------------- a lost reference
CONFIG = Path(__file__).resolve().parents[1] / 'config'
STEP_NS = 1_200_000  # the ticks a fifth late: a restarted tick clock would say 1 ms
BLEND_NS = 500_000_000  # hold_blend_s 0.5, the default
#: A scenario per plant and order of law: Example 1 (n = 2, Theorem 2, and the PID: order 1),
#: the two-link arm (two outputs, Theorem 3), the MEMS (n = 3, Theorem 1).
HOLD_SCENARIOS = ('example1_f_g_unknown', 'example1_pid', 'two_link', 'mems_adaptive')


class Tape(Spy):
    """A controller standing in for the law that keeps each step's state instant and input."""

    def __init__(self, loop):
        super().__init__(loop.controller)
        self._loop = loop
        self.steps = []  # (state instant, held, dt, controller state, reference)

    def step(self, t, dt, state, reference):
        self.steps.append((self._loop.state_ns, self._loop.hold.armed, dt, np.array(state),
                           np.array(reference)))
        return self._controller.step(t, dt, state, reference)

    def held(self):
        return [step for step in self.steps if step[1]]


def scenario_loop(name, sim_time=False, **overrides):
    """Return (loop, outputs, tape, plant, reference) of a scenario's controller."""
    scenario = load_scenario(CONFIG / ('%s.yaml' % name))
    outputs = Outputs()
    loop = ControllerLoop(dict(scenario.controller, **overrides), sim_time, outputs, now_ns=0)
    outputs.loop = loop
    tape = loop.controller = Tape(loop)
    return loop, outputs, tape, loop.plant, factory.make_reference(scenario.reference,
                                                                   loop.plant)


def moving(plant, t_ns):
    """Return a physical state near the plant's default, in motion: y' is not 0."""
    t = t_ns / NS_PER_S
    state = plant.default_initial_state
    if plant.name == 'mems':  # the gap only: the charge stays, and with it S > 0
        state[1] += 0.01 * math.sin(3.0 * t)
        state[2] = 0.03 * math.cos(3.0 * t)
        return state
    m = plant.n_outputs
    for i in range(m):
        state[i] = 0.3 + 0.2 * i + 0.2 * math.sin(3.0 * t + i)
        state[m + i] = 0.6 * math.cos(3.0 * t + i)
    return state


def joint_state(plant, state, t_ns):
    position, velocity = plant.to_joint_state(state, np.zeros(plant.n_inputs))
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return cdr.JointStateSample(sec, nanosec, plant.joint_names, tuple(position),
                                tuple(velocity), ())


def fields(sample):
    """Return the point of a reference sample (m, order + 1): its message fields."""
    return tuple(tuple(sample[:, k]) if k < sample.shape[1] else () for k in range(4))


def trajectory(plant, sample, t_ns):
    """Return a reference message of one point: ``sample`` (m, order + 1) at ``t_ns``."""
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return cdr.TrajectorySample(sec, nanosec, plant.output_names, (fields(sample),), (0,))


def drive(loop, start_ns, stop_ns, reference=None, state=True, t0_ns=0):
    """
    Run the loop every STEP_NS from ``start_ns`` to before ``stop_ns``; return the next time.

    The plant moves (`moving`); ``reference`` (a references.Reference, its time from
    ``t0_ns``) is sent every step if given; ``state`` False sends no state.
    """
    plant = loop.plant
    t_ns = start_ns
    while t_ns < stop_ns:
        if loop.trigger == 'state':
            loop.watch(t_ns)  # the node's steady timer
        if state:
            loop.on_state(joint_state(plant, moving(plant, t_ns), t_ns), t_ns, t_ns)
        if reference is not None:
            sample = reference.sample((t_ns - t0_ns) / NS_PER_S).copy()
            loop.on_reference(trajectory(plant, sample, t_ns), t_ns, t_ns)
        if loop.trigger == 'timer':
            loop.on_timer(t_ns, t_ns)
        t_ns += STEP_NS
    return t_ns


def outputs_of(plant, t_ns):
    """Return y^(0..n-1) of the moving plant at ``t_ns``, as (m, n)."""
    coordinates = plant.controller_state(moving(plant, t_ns))
    return coordinates.reshape(plant.relative_degree, plant.n_outputs).T


@pytest.mark.parametrize('order', [1, 2, 3])
@pytest.mark.parametrize('start', [(0.0, 0.0, 0.0, 0.0), (0.3, -2.0, 5.0, 60.0),
                                   (-1.0, 6.0, -40.0, -250.0)])
@pytest.mark.parametrize('end', [0.0, 0.8])
def test_a_set_point_blend_starts_where_told_and_comes_to_rest(order, start, end):
    blend = SetPointBlend(1, order, BLEND_NS)
    n = blend.order
    assert n == max(order, 2)  # N = 2: the minimum-jerk quintic
    blend.start(7, [start[:n + 1]], [end])
    assert [blend.value(0, k, 7) for k in range(n + 1)] == pytest.approx(start[:n + 1],
                                                                         abs=1e-9)
    # At T: the end point, derivatives 1..N zero, then exactly so from T on.
    before_end = [blend.value(0, k, 7 + BLEND_NS - 1) for k in range(n + 1)]
    np.testing.assert_allclose(before_end, [end] + [0.0] * n, atol=1e-3)
    for t_ns in (7 + BLEND_NS, 7 + 3 * BLEND_NS):
        assert [blend.value(0, k, t_ns) for k in range(n + 1)] == [end] + [0.0] * n
    # Each derivative is the slope of the one below it (central differences, 1 us apart).
    h_ns = 1000
    for t_ns in np.linspace(7 + h_ns, 7 + BLEND_NS - 2 * h_ns, 23).astype(int):
        for k in range(n):
            slope = (blend.value(0, k, t_ns + h_ns) - blend.value(0, k, t_ns - h_ns)) / (
                2 * h_ns / NS_PER_S)
            assert slope == pytest.approx(blend.value(0, k + 1, t_ns), rel=1e-5, abs=1e-3)
    out = np.full((1, n + 2), np.nan)  # a column beyond N: left as it is
    blend.write(out, 7 + BLEND_NS // 3)
    values = [blend.value(0, k, 7 + BLEND_NS // 3) for k in range(n + 1)]
    assert out[0, :n + 1].tolist() == values and math.isnan(out[0, -1])
    blend.write(out, 7 + BLEND_NS // 3, add=True)
    assert out[0, :n + 1].tolist() == [2 * value for value in values]


@pytest.mark.parametrize('trigger', ['timer', 'state'])
@pytest.mark.parametrize('name', HOLD_SCENARIOS)
def test_a_lost_reference_is_held_from_where_the_plant_is(name, trigger):
    """Its last point, reached by a blend from the plant's y, y' (no step), the law running."""
    loop, out, tape, plant, reference = scenario_loop(name, trigger=trigger)
    lost_ns = drive(loop, 0, 30 * STEP_NS, reference) - STEP_NS  # the last reference
    last = reference.sample(lost_ns / NS_PER_S).copy()
    computed = len(out.internals)
    end_ns = drive(loop, lost_ns + STEP_NS, lost_ns + BLEND_NS + 200 * STEP_NS)
    held = tape.held()
    # Every step computed and published, none of them the safe effort or a waiting one.
    assert len(out.internals) - computed == len(out.efforts) - computed == len(
        tape.steps) - computed
    assert len(held) >= (BLEND_NS + 170 * STEP_NS) // STEP_NS
    assert held[0][0] - lost_ns <= TIMEOUT_NS + 2 * STEP_NS
    assert all(dt == STEP_NS / NS_PER_S for _, _, dt, _, _ in tape.steps[1:])
    assert any(effort != (0.0,) * plant.n_inputs for effort in
               (message.effort for message in out.efforts[computed:]))
    # The switch: y_d^(0..n-1) are the plant's at that instant, y_d^(n..order) the lost
    # reference's (Taylor-moved, and constant: there is none above), so the law's go on.
    first_ns, _, _, _, first = held[0]
    n = plant.relative_degree
    columns = loop.controller.order + 1
    assert first.shape == (plant.n_outputs, columns)
    np.testing.assert_allclose(first[:, :min(n, columns)],
                               outputs_of(plant, first_ns)[:, :columns], rtol=0, atol=1e-12)
    if columns > n:
        np.testing.assert_allclose(first[:, n:], last[:, n:columns], rtol=0, atol=1e-9)
    # The blend: each derivative the slope of the one below it, tick to tick.
    h = STEP_NS / NS_PER_S
    for (_, _, _, _, before), (t_ns, _, _, _, now), (_, _, _, _, after) in zip(
            held, held[1:], held[2:]):
        if t_ns - first_ns < BLEND_NS - 2 * STEP_NS:
            slopes = (after[:, :-1] - before[:, :-1]) / (2 * h)
            np.testing.assert_allclose(slopes, now[:, 1:], rtol=1e-2, atol=1e-2)
    # Then the point: y_d of the last point, every derivative zero, exactly.
    settled = [step[4] for step in held if step[0] - first_ns >= BLEND_NS]
    assert settled
    for array in settled:
        assert array[:, 0].tolist() == last[:, 0].tolist()
        assert not array[:, 1:].any()
    status = loop.diagnostics(end_ns, end_ns)
    assert status.level == WARN
    assert status.message.startswith('no valid reference for ')
    assert status.message.endswith(': holding its last point, y_d = [%s], adaptation running' % (
        ', '.join('%g' % value for value in last[:, 0])))
    assert [severity for severity, _ in out.logs] == ['warning']
    assert out.logs[0][1].startswith('no valid reference for 0.02 s: holding its last point')
    assert out.reports == 1


@pytest.mark.parametrize('trigger', ['timer', 'state'])
def test_wall_time_samples_sent_ahead_are_followed_until_their_end(trigger):
    """
    Samples sent ahead are valid until the last one's instant; the watchdog runs from there.

    The messages are the samples from their step on, as the reference node's, further apart
    than the timeout: each tick takes the sample of its instant, and the lost reference holds
    the last sample.
    """
    loop, out, tape, plant, reference = scenario_loop('example1_f_g_unknown', trigger=trigger)
    every, ahead, messages = 25, 50, 4
    assert every * PERIOD_NS > TIMEOUT_NS
    offsets = tuple(j * PERIOD_NS for j in range(ahead + 1))
    for k in range(300):
        t_ns = k * PERIOD_NS
        if trigger == 'state':
            loop.watch(t_ns)
        if k % every == 0 and k < every * messages:
            samples = tuple(fields(reference.sample((t_ns + offset) / NS_PER_S).copy())
                            for offset in offsets)
            sec, nanosec = divmod(t_ns, NS_PER_S)
            loop.on_reference(cdr.TrajectorySample(sec, nanosec, plant.output_names, samples,
                                                   offsets), t_ns, t_ns)
            end_ns = t_ns + offsets[-1]
        loop.on_state(joint_state(plant, moving(plant, t_ns), t_ns), t_ns, t_ns)
        if trigger == 'timer':
            loop.on_timer(t_ns, t_ns)
    assert len(tape.steps) == 300
    followed = [step for step in tape.steps if step[0] <= end_ns]
    assert len(followed) == end_ns // PERIOD_NS + 1 and not any(step[1] for step in followed)
    for t_ns, _, _, _, array in followed:
        assert array.tolist() == reference.sample(t_ns / NS_PER_S).tolist()
    held = tape.held()
    assert end_ns + TIMEOUT_NS <= held[0][0] <= end_ns + TIMEOUT_NS + 2 * PERIOD_NS
    assert [severity for severity, _ in out.logs] == ['warning']
    assert out.logs[0][1].startswith('no valid reference for 0.02 s: holding its last point')
    assert loop.hold.point.tolist() == reference.sample(end_ns / NS_PER_S)[:, 0].tolist()


@pytest.mark.parametrize('trigger', ['timer', 'state'])
def test_reference_loss_safe_effort_keeps_the_old_behaviour(trigger):
    loop, out, tape, plant, reference = scenario_loop(
        'example1_f_g_unknown', trigger=trigger, reference_loss='safe_effort')
    lost_ns = drive(loop, 0, 30 * STEP_NS, reference) - STEP_NS
    computed = len(tape.steps)
    end_ns = drive(loop, lost_ns + STEP_NS, lost_ns + 100 * STEP_NS)
    assert TIMEOUT_NS // STEP_NS - 1 <= len(tape.steps) - computed <= TIMEOUT_NS // STEP_NS + 1
    assert not tape.held() and not loop.hold.armed
    assert out.efforts[-1].effort == (0.0,) and len(out.internals) == len(tape.steps)
    assert out.logs == [('warning', 'no valid reference for 0.02 s: publishing the safe effort '
                         '(zero) and freezing adaptation until one comes')]
    status = loop.diagnostics(end_ns, end_ns)
    assert status.level == ERROR
    assert status.message.endswith('safe effort (zero), adaptation frozen')
    # A new reference is followed at once, the tick clock restarted.
    drive(loop, end_ns, end_ns + 5 * STEP_NS, reference, t0_ns=end_ns)
    assert out.logs[-1][1].endswith('control resumes')
    assert tape.steps[-5][2] == PERIOD_NS / NS_PER_S


@pytest.mark.parametrize('trigger', ['timer', 'state'])
@pytest.mark.parametrize('name', ['example1_f_g_unknown', 'two_link'])
def test_a_lost_state_brings_the_safe_effort_while_the_reference_is_held(name, trigger):
    loop, out, tape, plant, reference = scenario_loop(name, trigger=trigger)
    lost_ns = drive(loop, 0, 30 * STEP_NS, reference) - STEP_NS
    stop_ns = drive(loop, lost_ns + STEP_NS, lost_ns + 100 * STEP_NS)  # held
    computed = len(tape.steps)
    end_ns = drive(loop, stop_ns, stop_ns + 60 * STEP_NS, state=False)
    assert len(tape.steps) - computed <= TIMEOUT_NS // STEP_NS + 1
    assert out.efforts[-1].effort == (0.0,) * plant.n_inputs
    assert len(out.internals) == len(tape.steps)  # nothing computed: adaptation frozen
    assert out.logs[-1][1].startswith('no valid state for 0.02 s: publishing the safe effort')
    status = loop.diagnostics(end_ns, end_ns)
    assert status.level == ERROR
    assert status.message.startswith('no valid state or reference for ')
    # The state again: the blend starts anew from where the plant is now (y_d'' from 0), the
    # first tick with the nominal dt.
    drive(loop, end_ns, end_ns + 3 * STEP_NS)
    t_ns, held, dt, _, first = tape.steps[-3]
    assert held and t_ns == end_ns and dt == PERIOD_NS / NS_PER_S
    np.testing.assert_allclose(first[:, :2], outputs_of(plant, end_ns), rtol=0, atol=1e-12)
    assert not first[:, 2:].any()
    assert loop.diagnostics(end_ns, end_ns).level == WARN


@pytest.mark.parametrize('trigger', ['timer', 'state'])
@pytest.mark.parametrize('name', HOLD_SCENARIOS)
def test_a_new_reference_is_followed_again_blended_from_the_held_point(name, trigger):
    loop, out, tape, plant, reference = scenario_loop(name, trigger=trigger)
    lost_ns = drive(loop, 0, 30 * STEP_NS, reference) - STEP_NS
    held = reference.sample(lost_ns / NS_PER_S)[:, 0].copy()
    back_ns = drive(loop, lost_ns + STEP_NS, lost_ns + 2 * BLEND_NS)
    # A restarted reference node: its own time from 0, stamped before the last reference
    # (its host's clock behind): let in, as the trip forgot the last stamp.
    t0_ns = back_ns - 40 * STEP_NS
    restarted = factory.make_reference(dict(
        load_scenario(CONFIG / ('%s.yaml' % name)).reference, kind='sine', amplitude=[0.1],
        frequency_hz=[1.0], phase=[1.0], offset=[0.2]), plant)
    resumed = len(tape.steps)
    end_ns = drive(loop, back_ns, back_ns + BLEND_NS + 50 * STEP_NS, restarted, t0_ns=t0_ns)
    assert loop.rejected_messages == {'state': 0, 'reference': 0}
    assert out.logs[-1] == ('info', 'valid reference again after %.3f s without: following '
                                    'it again, blended from the held point over 0.5 s' % (
                                        (back_ns - lost_ns - TIMEOUT_NS) / NS_PER_S))
    # (With trigger state the state of back_ns is computed before the reference comes.)
    assert sum(step[1] for step in tape.steps[resumed:]) == (trigger == 'state')
    steps = [step for step in tape.steps[resumed:] if not step[1]]
    # No step at the resumption: the held point at rest, then the blend onto the reference.
    start_ns, first = steps[0][0], steps[0][4]
    assert first[:, 0] == pytest.approx(held, abs=1e-12)
    assert not np.round(first[:, 1:], 9).any()
    # The point the step had (trigger state: the one before its state's, moved to it).
    shift_ns = STEP_NS if trigger == 'state' else 0
    for t_ns, _, _, _, array in steps:
        sample = TaylorShift(plant.n_outputs).array(fields(restarted.sample(
            (t_ns - shift_ns - t0_ns) / NS_PER_S)), shift_ns)[:, :array.shape[1]]
        if t_ns - start_ns >= BLEND_NS:
            assert array.tolist() == sample.tolist()  # the reference itself
        else:
            assert not np.allclose(array, sample)
    assert loop.diagnostics(end_ns, end_ns).level == OK


def test_a_state_lost_as_the_reference_comes_back_leaves_no_blend():
    """The reference back, then the state lost before a tick: after it, no blend to start."""
    loop, out, tape, plant, reference = scenario_loop('example1_f_g_unknown')
    lost_ns = drive(loop, 0, 30 * STEP_NS, reference) - STEP_NS
    quiet_ns = drive(loop, lost_ns + STEP_NS, lost_ns + 100 * STEP_NS)  # held, then no state
    back_ns = quiet_ns  # the first tick with the last state older than the timeout
    while back_ns - (quiet_ns - STEP_NS) <= TIMEOUT_NS:
        back_ns += STEP_NS
    drive(loop, quiet_ns, back_ns, state=False)  # the loop ticks on without a state
    loop.on_reference(trajectory(plant, reference.sample(0.0), back_ns), back_ns, back_ns)
    loop.on_timer(back_ns, back_ns)  # the state's trip, before any tick on the new reference
    assert out.logs[-1][1].startswith('no valid state for 0.02 s')
    computed = len(tape.steps)
    drive(loop, back_ns + STEP_NS, back_ns + 10 * STEP_NS, reference, t0_ns=back_ns)
    assert len(tape.steps) - computed == 9
    assert not any(held for _, held, _, _, _ in tape.steps[computed:])
    for t_ns, _, _, _, array in tape.steps[computed:]:
        expected = reference.sample((t_ns - back_ns) / NS_PER_S)
        assert array.tolist() == expected.tolist()  # at once: no blend


def test_lockstep_waits_for_a_lost_reference_and_holds_nothing():
    loop, out, tape, plant, reference = scenario_loop('example1_f_g_unknown', sim_time=True,
                                                      trigger='state')
    for k in range(5):
        t_ns = k * PERIOD_NS
        loop.on_reference(trajectory(plant, reference.sample(t_ns / NS_PER_S), t_ns), t_ns, 0)
        loop.on_state(joint_state(plant, moving(plant, t_ns), t_ns), t_ns, 0)
    assert len(out.efforts) == 5
    loop.on_state(joint_state(plant, moving(plant, 5 * PERIOD_NS), 5 * PERIOD_NS),
                  5 * PERIOD_NS, 0)
    loop.watch(TIMEOUT_NS + 1)
    assert len(out.efforts) == 5 and not loop.hold.armed
    assert 'no valid reference for 0.02 s: waiting (simulated time' in out.logs[-1][1]
    status = loop.diagnostics(TIMEOUT_NS + 1, 0)
    assert (status.level, status.message.endswith(': waiting')) == (WARN, True)


@pytest.mark.parametrize('interval', [51, 2, 1])
def test_an_own_stall_of_the_loop_is_not_a_missing_state(interval):
    """A timer tick 50 ms late finds the state 51 ms old: not stale, the loop was not running."""
    loop, out = make_loop()
    t_ns = run_timer(loop, out, 5) - PERIOD_NS  # the last tick, and the last state
    late_ns = t_ns + interval * PERIOD_NS
    loop.on_timer(late_ns, late_ns)
    assert loop.watch_inputs.stale() == [] and not any(
        severity == 'warning' for severity, _ in out.logs)
    assert loop.own_stalls == (1 if interval > 1 else 0)
    entries = dict(loop.diagnostics(late_ns, late_ns).entries)
    assert entries['own_stalls'] == str(loop.own_stalls)


def test_a_state_missing_while_the_loop_runs_still_trips_after_the_timeout():
    """After an own stall, a simulator that stays silent trips the watchdog 20 ticks later."""
    loop, out = make_loop()
    t_ns = run_timer(loop, out, 5)
    t_ns += 50 * PERIOD_NS
    loop.on_timer(t_ns, t_ns)
    ticks = 0
    while not loop.watch_inputs.stale():
        t_ns += PERIOD_NS
        ticks += 1
        loop.on_timer(t_ns, t_ns)
    assert ticks == TIMEOUT_NS // PERIOD_NS


# ------------------------------------------------------------- a robot's topics and trajectories
class References(Spy):
    """A Spy that keeps the reference of each step, y_d^(0..order)."""

    def __init__(self, controller):
        super().__init__(controller)
        self.references = []

    def step(self, t, dt, x, reference):
        self.references.append(np.array(reference))
        return self._controller.step(t, dt, x, reference)


def waypoints(stamp_ns, times_s, positions, velocities=None, names=('x',)):
    """Return a planner's JointTrajectory: points far apart (positions, velocities optional)."""
    sec, nanosec = divmod(stamp_ns, NS_PER_S)
    points = tuple(((y,), () if velocities is None else (velocities[k],), (), ())
                   for k, y in enumerate(positions))
    return cdr.TrajectorySample(sec, nanosec, names, points,
                                tuple(round(t * NS_PER_S) for t in times_s))


def run_trajectory(loop, out, message, ticks, received_ns=0, x=0.1):
    """Feed ``message`` at ``received_ns``, then states and timer ticks from there."""
    loop.on_state(state(received_ns, x=x), received_ns, received_ns)
    loop.on_reference(message, received_ns, received_ns)
    t_ns = received_ns
    for _ in range(ticks):
        loop.on_state(state(t_ns, x=x), t_ns, t_ns)
        loop.on_timer(t_ns, t_ns)
        t_ns += PERIOD_NS
    return t_ns


def test_a_planners_waypoints_are_followed_as_jtc_interpolates_them():
    """Points 0.2 s apart: each tick's y_d is the cubic of the points, from the plant's state."""
    from adaptive_rbf_control.trajectories import Trajectory
    loop, out = make_loop()
    loop.controller = spy = References(loop.controller)
    message = waypoints(0, [0.2, 0.4], [0.5, 0.3], [0.0, 0.0])
    run_trajectory(loop, out, message, 500)
    expected = Trajectory(0, [200_000_000, 400_000_000], list(message.points),
                          ((0.1,), (0.0,)), 2)
    sample = np.empty((1, 3))
    for k, got in enumerate(spy.references):
        np.testing.assert_allclose(got, expected.sample(k * PERIOD_NS, sample), atol=1e-12)
    assert spy.references[200][0, 0] == pytest.approx(0.5)  # through the waypoints
    assert spy.references[-1][0].tolist() == [0.3, 0.0, 0.0]  # the last point held
    # Valid to its end and after: no reference timeout while it runs, though no message came.
    assert loop.watch_inputs.watchdogs['reference'].episodes == 0
    assert not any('no valid reference' in text for _, text in out.logs)


def test_a_zero_stamp_starts_now_and_a_later_one_waits():
    loop, out = make_loop()
    loop.controller = spy = References(loop.controller)
    start_ns = 50 * PERIOD_NS
    run_trajectory(loop, out, waypoints(0, [0.1], [0.5]), 10, received_ns=start_ns)
    assert spy.references[0][0, 0] == pytest.approx(0.1)  # from where the plant is, now
    loop, out = make_loop()
    loop.controller = spy = References(loop.controller)
    run_trajectory(loop, out, waypoints(start_ns, [0.1], [0.5]), 60)
    held = [r[0, 0] for r in spy.references[:50]]
    assert held == pytest.approx([0.1] * 50)  # the plant's state held until the start
    assert spy.references[50][0, 0] == pytest.approx(0.1)
    assert spy.references[59][0, 0] > 0.1


def test_a_replacement_trajectory_starts_from_the_one_it_replaces():
    """Mid-way: y_d and y_d' continuous at the switch, then the new points."""
    loop, out = make_loop()
    loop.controller = spy = References(loop.controller)
    t_ns = run_trajectory(loop, out, waypoints(0, [0.2], [0.5], [0.0]), 100)
    before = spy.references[-1]
    run_trajectory(loop, out, waypoints(0, [0.3], [-0.2], [0.0]), 400, received_ns=t_ns)
    switch = spy.references[100]
    step = 1e-3
    assert abs(switch[0, 0] - before[0, 0]) < 2 * step * abs(before[0, 1]) + 1e-9
    assert abs(switch[0, 1] - before[0, 1]) < 2 * step * abs(before[0, 2]) + 1e-9
    assert spy.references[-1][0, 0] == pytest.approx(-0.2)


def test_samples_after_a_trajectory_take_over():
    """The reference node's stream (one point at the stamp) replaces a planner's trajectory."""
    loop, out = make_loop()
    t_ns = run_trajectory(loop, out, waypoints(0, [0.5], [0.5]), 10)
    assert loop.trajectory is not None
    run_timer(loop, out, 5, start_ns=t_ns)
    assert loop.trajectory is None and internal(out, 'e') == pytest.approx(0.2 - 0.1)


def test_a_trajectory_without_positions_is_refused():
    loop, out = make_loop()
    message = waypoints(0, [0.2, 0.4], [0.5, 0.3])
    bad = message._replace(points=(((), (0.0,), (), ()),) * 2)
    loop.on_reference(bad, 0, 0)
    assert loop.rejected_messages['reference'] == 1 and loop.trajectory is None


@pytest.mark.parametrize('names', [('joint1', 'joint2'), ('joint2', 'gripper', 'joint1')])
def test_the_robots_joint_names_in_any_order(names):
    """The ``joints`` are the arm's names: state and reference by those, in any order."""
    values = dict(load_scenario(Path(__file__).resolve().parents[1] / 'config' / 'ros2_control'
                                / 'two_link.yaml').controller)
    values['joints'] = ['shoulder', 'elbow']
    outputs = Outputs()
    loop = ControllerLoop(values, False, outputs, now_ns=0)
    outputs.loop = loop
    renamed = {'joint1': 'shoulder', 'joint2': 'elbow', 'gripper': 'gripper'}
    position = {'joint1': 0.1, 'joint2': 0.2, 'gripper': math.nan}
    loop.on_state(cdr.JointStateSample(0, 0, tuple(renamed[n] for n in names),
                                       tuple(position[n] for n in names),
                                       tuple(0.0 for _ in names), ()), 0, 0)
    assert loop.rejected_messages['state'] == 0
    assert list(loop.state.position) == [0.1, 0.2] and loop.state.name == ('shoulder', 'elbow')
    sample = ((0.3, 0.4), (0.0, 0.0), (0.0, 0.0), ())
    swapped = ((0.4, 0.3), (0.0, 0.0), (0.0, 0.0), ())
    loop.on_reference(cdr.TrajectorySample(0, 0, ('elbow', 'shoulder'), (swapped,), (0,)), 0, 0)
    assert loop.rejected_messages['reference'] == 0
    assert [list(f) for f in loop.references.point] == [list(f) for f in sample]


def test_a_float64_multi_array_effort_is_exact_and_needs_the_timer():
    """effort_output float64_multi_array: the effort's bytes; trigger state is refused."""
    from adaptive_rbf_control.config import ConfigError
    values = dict(load_scenario(Path(__file__).resolve().parents[1] / 'config' / 'ros2_control'
                                / 'two_link.yaml').controller)
    loop = ControllerLoop(values, False, Outputs(), now_ns=0)
    assert isinstance(loop.effort_out, cdr.Float64MultiArrayWriter)
    loop.effort_out.effort[:] = [1.5, -2.5]
    assert cdr.float64_multi_array(loop.effort_out.data()) == (1.5, -2.5)
    values['trigger'] = 'state'
    with pytest.raises((ValueError, ConfigError), match='use trigger timer'):
        ControllerLoop(values, False, Outputs(), now_ns=0)


def test_a_reference_without_points_is_refused_not_raised():
    loop, out = make_loop()
    loop.on_reference(cdr.TrajectorySample(0, 0, ('x',), (), ()), 0, 0)
    assert loop.rejected_messages['reference'] == 1


class CommandOutputs(Outputs):
    """The node's side with effort_output float64_multi_array: the commands' data."""

    def publish_effort(self) -> None:
        self.efforts.append(cdr.float64_multi_array(bytes(self.loop.effort_out.buffer)))


@pytest.mark.parametrize('sim_time', [False, True], ids=['wall-time', 'clock-gazebo'])
def test_a_robot_command_loop_follows_a_trajectory_and_trips_to_the_safe_effort(sim_time):
    """
    Float64MultiArray out, joint names in, a planner's trajectory: in wall time and on /clock.

    The watchdog behaves as with the stamped effort: with no state for the timeout the safe
    effort (zero, in the limits) goes out as a command.
    """
    values = dict(load_scenario(Path(__file__).resolve().parents[1] / 'config' / 'ros2_control'
                                / 'two_link.yaml').controller)
    outputs = CommandOutputs()
    loop = ControllerLoop(values, sim_time, outputs, now_ns=0)
    outputs.loop = loop
    trajectory = cdr.TrajectorySample(0, 0, ('joint2', 'joint1'), (
        ((0.6, 0.2), (0.0, 0.0), (), ()), ((0.4, 0.1), (0.0, 0.0), (), ())),
        (200_000_000, 400_000_000))
    names = ('gripper', 'joint2', 'joint1')
    t_ns = 0
    for k in range(300):
        loop.on_state(cdr.JointStateSample(t_ns // NS_PER_S, t_ns % NS_PER_S, names,
                                           (0.0, 0.5236, 0.0), (0.0, 0.0, 1.0), ()), t_ns, t_ns)
        if k == 0:
            loop.on_reference(trajectory, t_ns, t_ns)
        loop.on_timer(t_ns, t_ns)
        t_ns += PERIOD_NS
    assert loop.rejected_messages == {'state': 0, 'reference': 0}
    assert len(outputs.efforts) == 300 and all(len(e) == 2 for e in outputs.efforts)
    assert loop.trajectory is not None
    while not loop.watch_inputs.stale():
        loop.on_timer(t_ns, t_ns)
        t_ns += PERIOD_NS
        if sim_time and t_ns > 10 * TIMEOUT_NS:
            break  # on /clock the loop waits: nothing is integrated without an effort
    if not sim_time:
        assert outputs.efforts[-1] == (0.0, 0.0)
