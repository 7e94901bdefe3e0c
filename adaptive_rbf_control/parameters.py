"""
Every node's parameters: name, type, default, range, description and whether it is read-only.

One table per executable. The ROS nodes declare their parameters from these tables (with a
``ParameterDescriptor`` carrying the description and range), and the offline runner validates a
scenario's YAML section against the same table, so a value that a node would reject is rejected
offline with the same reason. Importing this module never imports rclpy.

Names follow the paper's symbols where it has one: ``kv`` (k_v, K_v), ``lambda`` (lambda_1 ...
lambda_{n-1}, or the diagonal of Lambda), ``F`` and ``G`` (the adaptation gains, F = F I and
G = G I), ``g_l`` (the lower bound of g).
"""

from dataclasses import dataclass
import math
from typing import Any, Iterable, Mapping, Optional, Sequence, Tuple, Union

from adaptive_rbf_control.choices import (
    ADAPTIVE_LAWS, ANTI_WINDUP, DISTURBANCE_KINDS, EFFORT_INTERFACES, LAWS, NETWORK_LAWS,
    PROJECTIONS,
    REFERENCE_KINDS, REFERENCE_LOSSES, ROBUST_MODIFICATIONS, SAFE_EFFORTS, SLIDING_SWITCHES,
    TRIGGERS)
from adaptive_rbf_control.timebase import NS_PER_S, period_ns

Value = Union[bool, int, float, str, Sequence[float], Sequence[int], Sequence[str]]

PLANTS = ('benchmark', 'mems', 'two_link')
SIMULATORS = {'benchmark': 'siso_sim', 'mems': 'mems_sim', 'two_link': 'two_link_sim'}


@dataclass(frozen=True)
class ParameterSpec:
    """
    One parameter of a node.

    Attributes
    ----------
    name : str
        The ROS parameter name (dots separate groups, as in ``rbf.neurons``).
    default : bool, int, float, str or list
        The value used when the YAML file does not set it; its Python type is the parameter's
        type (a list of floats is a double array, and so on).
    description : str
        What it is, with its unit.
    read_only : bool
        Structural parameters (law, order, neuron count, centres, seed) are fixed at start.
    low, high : float, optional
        Inclusive bounds on a number, or on every element of an array.
    low_open : bool
        When True the lower bound is exclusive (``> low`` rather than ``>= low``).
    choices : tuple of str, optional
        Allowed values of a string, or of every element of a string array.
    laws : tuple of str, optional
        The laws this parameter belongs to (a controller declares those of its ``law``
        only); None: every law's.
    relation : AtLeastPeriods, optional
        A rule that ties this parameter to another of the same table (see `check_relations`).
    element : str, optional
        The type of the elements of an array whose default is empty (``'int'``); only such
        an array may be empty.

    """

    name: str
    default: Value
    description: str
    read_only: bool = False
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    choices: Optional[Tuple[str, ...]] = None
    laws: Optional[Tuple[str, ...]] = None
    relation: Optional['AtLeastPeriods'] = None
    element: Optional[str] = None

    @property
    def kind(self) -> str:
        """Return the parameter's type name: bool, int, double, string or ``<type>_array``."""
        if self.element is not None:
            return self.element + '_array'
        return _kind_of(self.default)

    def allowed(self) -> str:
        """Say in words what values are allowed."""
        what = {'bool': 'true or false', 'int': 'an integer', 'double': 'a finite number',
                'string': 'a string', 'double_array': 'a list of finite numbers',
                'int_array': 'a list of integers',
                'string_array': 'a list of strings'}[self.kind]
        if self.choices is not None:
            what += ' from {' + ', '.join(self.choices) + '}'
        number = '%d' if self.kind.startswith('int') else '%g'
        if self.low is not None and self.high is not None and not self.low_open:
            what += (' in [%s, %s]' % (number, number)) % (self.low, self.high)
        elif self.low is not None:
            what += ((' > ' if self.low_open else ' >= ') + number) % self.low
            if self.high is not None:
                what += (' and <= ' + number) % self.high
        elif self.high is not None:
            what += (' <= ' + number) % self.high
        return what

    def check(self, value: Any) -> Value:
        """
        Return ``value`` converted to this parameter's type, or raise ValueError.

        Types are strict, as rclpy's are: YAML ``20`` is an integer and is refused where a
        double is expected, with a reason that says to write ``20.0``.
        """
        kind = self.kind
        if kind.endswith('_array'):
            if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
                raise ValueError(self._reason(value))
            items = [self._check_scalar(kind[:-6], v, value) for v in value]
            if not items and self.element is None:
                raise ValueError('%s must not be empty: it must be %s' % (self.name,
                                                                          self.allowed()))
            return items
        return self._check_scalar(kind, value, value)

    def _check_scalar(self, kind: str, v: Any, whole: Any):
        if kind == 'bool':
            if not isinstance(v, bool):
                raise ValueError(self._reason(whole))
            return v
        if kind == 'string':
            if not isinstance(v, str) or (self.choices is not None and v not in self.choices):
                raise ValueError(self._reason(whole))
            return v
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(self._reason(whole))
        if kind == 'int':
            if not isinstance(v, int):
                raise ValueError(self._reason(whole))
        elif isinstance(v, int):
            raise ValueError(self._reason(whole) + '; write %d.0, not %d: ROS parameters are '
                             'strictly typed' % (v, v))
        elif not math.isfinite(v):
            raise ValueError(self._reason(whole))
        too_low = self.low is not None and (v <= self.low if self.low_open else v < self.low)
        too_high = self.high is not None and v > self.high
        if too_low or too_high:
            raise ValueError(self._reason(whole))
        return v

    def _reason(self, value: Any) -> str:
        return '%s must be %s (got %r)' % (self.name, self.allowed(), value)


def _kind_of(default: Value) -> str:
    if isinstance(default, bool):
        return 'bool'
    if isinstance(default, int):
        return 'int'
    if isinstance(default, float):
        return 'double'
    if isinstance(default, str):
        return 'string'
    first = default[0]
    return _kind_of(first) + '_array'


@dataclass(frozen=True)
class AtLeastPeriods:
    """
    A cross-field rule: a duration (s) of at least ``periods`` periods of the rate ``rate``.

    The duration and the period are compared in integer nanoseconds, as the nodes count them.
    """

    rate: str
    periods: int = 2

    def reason(self, value: float, values: Mapping[str, Any]) -> Optional[str]:
        """Return why ``value`` breaks the rule given the other ``values``, or None."""
        period = period_ns(values[self.rate])
        if round(value * NS_PER_S) >= self.periods * period:
            return None
        return 'must be at least %d periods of %s = %g Hz, %g s (got %g)' % (
            self.periods, self.rate, values[self.rate], self.periods * period / NS_PER_S, value)


class RelationError(ValueError):
    """A set of values that breaks a cross-field rule; ``name`` is the parameter it is about."""

    def __init__(self, name: str, reason: str) -> None:
        super().__init__('%s: %s' % (name, reason))
        self.name = name


def _p(name, default, description, **kw) -> ParameterSpec:
    return ParameterSpec(name, default, description, **kw)


POSITIVE = {'low': 0.0, 'low_open': True}
NON_NEGATIVE = {'low': 0.0}
# Which laws a controller parameter belongs to.
_ADAPTIVE = {'laws': ADAPTIVE_LAWS}
_NETWORK = {'laws': NETWORK_LAWS}
_MODEL_FREE = {'laws': ('model_free',)}
_THEOREM2 = {'laws': ('theorem2',)}
_PID = {'laws': ('pid',)}
_LQR = {'laws': ('lqr',)}
#: Default of both watchdogs (s): 20 periods at 1 kHz. On a loaded 2-core machine the
#: wall-time loop's state gaps measured p99.9 5.4 ms with a few over 10 ms in 18 s; a timeout
#: of a few periods would trip on those scheduling stalls. With this one, 20 s of the loop
#: beside four CPU-bound processes (621 Hz achieved) tripped neither watchdog.
WATCHDOG_TIMEOUT_S = 0.02
#: Default rate of the lockstep simulator's /clock (Hz of simulated time): every 10 steps at
#: 1 kHz. Measured on Example 1 (Theorem 2, 2-core machine), lockstep steps/s: /clock every
#: step 1.7e3, every 5, 10 or 20 steps 2.2e3 to 2.4e3 alike; every 50 steps stalls (its
#: look-ahead and period exceed the default stamp_tolerance_s). 10 steps keeps a wide margin.
CLOCK_RATE_HZ = 100.0


def _realtime(priority: int, advice: str) -> tuple:
    """Return the real-time options of a node, its SCHED_FIFO priority ``priority`` by default."""
    return (
        _p('thread_priority', priority, "SCHED_FIFO priority of the node's threads (its "
           "executor's and its DDS threads), as controller_manager's; 0: the process's own "
           'scheduling (normal, or what chrt gave it); ' + advice + '; refused by the system: '
           'one warning, and the node runs on', read_only=True, low=0, high=99),
        _p('cpu_affinity', [], 'CPUs the node runs on (their numbers); empty: any',
           read_only=True, low=0, high=4095, element='int'),
        _p('lock_memory', False, "lock the process's memory in RAM (mlockall), so no page of "
           'it is swapped out or faulted in while the loop runs', read_only=True),
    )


#: The real-time options of the loop's nodes, with ros2_control's controller_manager's names,
#: meaning and default priority (:mod:`adaptive_rbf_control.realtime`).
REALTIME = _realtime(50, "50, controller_manager's default")

#: The robot's names of the plant's joints (controller and reference).
JOINTS = _p('joints', [], "the robot's names of the joints the law controls, in the plant's "
            'joint order (state may carry them in any order among others, as '
            "joint_state_broadcaster's /joint_states does; a reference names them in any "
            "order); empty: the plant's own names", read_only=True, element='string')

CONTROLLER = (
    _p('law', 'theorem2', 'control law: theorem1 (f unknown, g known), theorem2 (f and g '
       'unknown), theorem3 (MIMO, g known), pid or lqr', read_only=True, choices=LAWS),
    _p('plant', 'benchmark', 'the plant the loop runs on (sets the state map and, for '
       'theorem1/theorem3/lqr, the known model)', read_only=True, choices=PLANTS),
    _p('rate_hz', 1000.0, 'controller rate (Hz); also the lockstep step of the simulator',
       read_only=True, low=1.0, high=10000.0),
    _p('trigger', 'timer', 'when the effort is computed: timer (fixed-rate wall/sim timer) or '
       'state (on each state message; exact lockstep)', read_only=True, choices=TRIGGERS),
    _p('kv', 20.0, 'k_v of (3)/(17), K_v = k_v I of (31): gain on the filtered error r (1/s)',
       **POSITIVE, high=1.0e6, **_NETWORK),
    _p('lambda', [15.0], 'lambda_1..lambda_{n-1} of the filtered error (2) (SISO; the '
       'polynomial must be Hurwitz), or the diagonal of Lambda (MIMO)', **POSITIVE, high=1.0e6,
       **_NETWORK),
    _p('F', 5.0, 'adaptation gain F = F I of the f network, (12)/(24)/(41)', **POSITIVE,
       high=1.0e6, **_NETWORK),
    _p('G', 1.0, 'adaptation gain G = G I of the g network, (26) (theorem2)', **POSITIVE,
       high=1.0e6, **_THEOREM2),
    _p('g_l', 1.0, 'known lower bound g_l of g(x) > 0 (theorem2)', **POSITIVE, high=1.0e6,
       **_THEOREM2),
    _p('projection', 'discrete_safe', 'projection of the g network (theorem2): paper = (26) '
       'exactly; discrete_safe = (26) plus a minimum-norm correction keeping g_hat(x) >= g_l',
       choices=PROJECTIONS, **_THEOREM2),
    _p('sliding_switch', 'saturation', 'switch of the sliding term u2 (theorem2): saturation '
       'or tanh with boundary_layer (no chattering at a finite rate), or sign (the paper)',
       choices=SLIDING_SWITCHES, **_THEOREM2),
    _p('boundary_layer', 0.05, 'width of the boundary layer of the saturation/tanh switch '
       '(units of r); must be > 0 for those', **NON_NEGATIVE, high=1.0e6, **_THEOREM2),
    _p('robust_modification', 'none', 'robust weight update: none (the paper), sigma '
       '(sigma-modification) or e_modification', choices=ROBUST_MODIFICATIONS, **_ADAPTIVE),
    _p('sigma', 0.0, 'gain of the sigma- or e-modification', **NON_NEGATIVE, high=1.0e6,
       **_ADAPTIVE),
    _p('effort_min', [-1.0e6], 'lower effort limit, one value or one per input (effort unit)'),
    _p('effort_max', [1.0e6], 'upper effort limit, one value or one per input (effort unit)'),
    _p('kp', [100.0], 'PID proportional gain, one value or one per output', **NON_NEGATIVE,
       **_PID),
    _p('ki', [10.0], 'PID integral gain (1/s), one value or one per output', **NON_NEGATIVE,
       **_PID),
    _p('kd', [20.0], 'PID derivative gain (s), one value or one per output', **NON_NEGATIVE,
       **_PID),
    _p('anti_windup', 'back_calculation', 'PID anti-windup: back_calculation or clamping',
       choices=ANTI_WINDUP, **_PID),
    _p('lqr_q', [1.0], 'LQR state weight: the diagonal of Q (one value per state)',
       read_only=True, **NON_NEGATIVE, **_LQR),
    _p('lqr_r', [1.0], 'LQR effort weight: the diagonal of R (one value per input)',
       read_only=True, **POSITIVE, **_LQR),
    _p('lqr_set_point', [0.5], 'LQR: the output value whose equilibrium the regulator is '
       'designed about and regulates to (one per output)', read_only=True, **_LQR),
    _p('lqr_discrete', True, 'design the LQR on the ZOH discretisation at rate_hz (true) or '
       'in continuous time (false)', read_only=True, **_LQR),
    _p('rbf.neurons', 30, 'number of Gaussian neurons of each network', read_only=True,
       low=1, high=10000, **_NETWORK),
    _p('rbf.centre_low', [0.0], 'lower corner of the box the centres are drawn from, one '
       'value or one per network input', read_only=True, **_NETWORK),
    _p('rbf.centre_high', [1.0], 'upper corner of the box the centres are drawn from',
       read_only=True, **_NETWORK),
    _p('rbf.width', [1.0], 'Gaussian width sigma, one value or one per network input '
       '(units of the input)', read_only=True, **POSITIVE, **_NETWORK),
    _p('rbf.normalised', False, 'normalise the basis of the f network to sum 1',
       read_only=True, **_NETWORK),
    _p('rbf.normalised_g', True, 'normalise the basis of the g network (theorem2) to sum 1: '
       'g_hat is then a convex combination of P, which discrete_safe keeps >= g_l',
       read_only=True, **_THEOREM2),
    _p('rbf.seed', 1, 'seed of the random centres of the f network (the g network uses '
       'seed + 1)', read_only=True, low=0, **_NETWORK),
    _p('rbf.initial_weight', 0.0, 'initial value of every weight of the f network',
       read_only=True, **_NETWORK),
    _p('kappa', 0.1, "e-modification gain kappa of the weight update W' = F psi r^T - "
       'kappa F |r| (W - W(0)) (model_free; 0: the plain gradient law)', **NON_NEGATIVE,
       high=1.0e6, **_MODEL_FREE),
    _p('kz', 0.0, 'gain of the robust term v = -kz (|W| + weight_bound) r (model_free; 0: '
       'none)', **NON_NEGATIVE, high=1.0e6, **_MODEL_FREE),
    _p('weight_bound', 0.0, "Z_B, the bound on the ideal weights' norm in the robust term "
       '(model_free)', **NON_NEGATIVE, high=1.0e9, **_MODEL_FREE),
    _p('g_hat_initial', 2.0, "initial estimate g_hat of g, scaled into the g network's "
       'weights at start; must exceed g_l (theorem2)', read_only=True, **POSITIVE,
       **_THEOREM2),
    _p('state_timeout_s', WATCHDOG_TIMEOUT_S, 'watchdog: with no valid state for this long '
       '(wall time, s; at least 2 periods) the controller publishes safe_effort and freezes '
       'adaptation until one comes; with no valid reference for this long it does what '
       'reference_loss says (with use_sim_time it only reports the stall)',
       read_only=True, **POSITIVE, high=60.0, relation=AtLeastPeriods('rate_hz')),
    _p('safe_effort', 'zero', 'effort published when none can be computed (stale or refused '
       'input, shutdown): zero (0 clipped into the effort limits) or hold (the last effort '
       'computed)', read_only=True, choices=SAFE_EFFORTS),
    _p('reference_loss', 'hold', 'wall time, state valid, no valid reference for '
       'state_timeout_s: hold (follow its last point as a set point, reached from where the '
       'plant is by a smooth blend over hold_blend_s, adaptation running, WARN) or '
       'safe_effort (publish safe_effort and freeze adaptation, ERROR); with use_sim_time the '
       'loop waits', read_only=True, choices=REFERENCE_LOSSES),
    _p('hold_blend_s', 0.5, 'reference_loss hold: duration of the blends (s; at least 2 '
       'periods; minimum-jerk for n = 2): from the plant to the held point, and from the held '
       'point onto a new reference', read_only=True, **POSITIVE, high=60.0,
       relation=AtLeastPeriods('rate_hz')),
    _p('stamp_tolerance_s', 0.1, 'a state or reference stamped further than this ahead of '
       "the controller's clock is refused (s); the clocks of two hosts must agree within it, "
       "and in lockstep it must cover the simulator's /clock period plus the reference's "
       'look_ahead_s (the clock stands at the last /clock)',
       read_only=True, **POSITIVE, high=3600.0),
    JOINTS,
    _p('effort_output', 'joint_state', 'what effort carries: joint_state (sensor_msgs/'
       'JointState stamped with its state, the inputs by name) or float64_multi_array '
       '(std_msgs/Float64MultiArray, one value per input in order, as a ros2_control '
       'JointGroupEffortController takes on ~/commands; trigger timer only: it has no stamp)',
       read_only=True, choices=EFFORT_INTERFACES),
) + REALTIME

REFERENCE = (
    _p('plant', 'benchmark', 'the plant whose outputs the reference is for', read_only=True,
       choices=PLANTS),
    _p('kind', 'sine', 'trajectory: sine, constant or smooth_step', read_only=True,
       choices=REFERENCE_KINDS),
    _p('order', 2, 'highest derivative published (the relative degree n)', read_only=True,
       low=0, high=3),
    _p('rate_hz', 1000.0, "the samples' rate (Hz): a message carries the samples of "
       "several steps, a period apart; in lockstep the simulator's rate", read_only=True,
       low=1.0, high=10000.0),
    _p('publish_rate_hz', CLOCK_RATE_HZ, 'wall time: messages a second (Hz), each with the '
       'samples from the current step to look_ahead_s ahead, which the controller follows '
       'until the next; ignored with use_sim_time (the messages go out on /clock)',
       read_only=True, low=1.0, high=10000.0),
    _p('look_ahead_s', 2.0 / CLOCK_RATE_HZ, 'how far ahead a message carries the samples (s, '
       'rounded to whole periods of rate_hz, at least one): in wall time from the current step, '
       'at least 1/publish_rate_hz; in lockstep, on each /clock, those not published yet, at '
       "least the simulator's /clock period (1/clock_rate_hz); within the controller's "
       'stamp_tolerance_s', read_only=True, **POSITIVE, high=1.0),
    _p('start_with_loop', True, 'wall time: publish y_d(0) until the first message on '
       'controller/internals (the loop closing: the first tick; published whatever effort_output '
       'is) and count t from it (true), or count t from the first subscriber of reference '
       '(false: for a reference that drives something else); ignored with use_sim_time',
       read_only=True),
    JOINTS,
    _p('amplitude', [1.0], 'sine amplitude, one per output (output unit)'),
    _p('frequency_hz', [1.0], 'sine frequency (Hz), one per output', **NON_NEGATIVE),
    _p('phase', [0.0], 'sine phase (rad), one per output'),
    _p('offset', [0.0], 'sine offset, or the constant set point, one per output'),
    _p('initial', [0.0], 'smooth step: value before the step, one per output'),
    _p('final', [1.0], 'smooth step: value after the step, one per output'),
    _p('start_s', 0.0, 'smooth step: start time (s)', **NON_NEGATIVE),
    _p('duration_s', 1.0, 'smooth step: duration (s)', **POSITIVE),
) + REALTIME

SIMULATOR = (
    _p('rate_hz', 1000.0, 'step rate (Hz): one zero-order-hold period of the effort per step',
       read_only=True, low=1.0, high=10000.0),
    _p('substeps', 1, 'RK4 substeps per period', read_only=True, low=1, high=1000),
    _p('initial_state', [0.0], 'initial physical state (plant units); a single 0.0 means the '
       'default of the plant', read_only=True),
    _p('lockstep', False, 'true: advance one step only when the effort for the current step '
       'has arrived, publishing /clock (simulated time; run the others with use_sim_time); '
       'false: a wall-time timer, as the controller and reference run by default',
       read_only=True),
    _p('clock_rate_hz', CLOCK_RATE_HZ, 'lockstep: /clock is published every round(rate_hz / '
       'clock_rate_hz) steps (every step if that is below 1; Hz of simulated time) and with '
       "every step sent again; the reference's look_ahead_s must cover its period, and the "
       "states, up to that period ahead of the other nodes' clocks, must stay within the "
       "controller's stamp_tolerance_s", read_only=True, **POSITIVE, high=10000.0),
    _p('start_subscribers', 1, 'lockstep: step 0 is published once state has this many '
       'subscribers (the controller; the scenario runner asks for one more when it records)',
       read_only=True, low=1, high=100),
    _p('disturbance_kinds', ['none'], 'output disturbances: step or sine, one per '
       'disturbance (none: no disturbance)', read_only=True, choices=DISTURBANCE_KINDS),
    _p('disturbance_times_s', [0.0], 'time of each step, or start of each sine (s)',
       read_only=True, **NON_NEGATIVE),
    _p('disturbance_magnitudes', [0.0], 'size of each disturbance (output unit)',
       read_only=True),
    _p('disturbance_durations_s', [0.0], 'duration of each sine (s); ignored for a step',
       read_only=True, **NON_NEGATIVE),
    _p('disturbance_frequencies_hz', [0.0], 'frequency of each sine (Hz)', read_only=True,
       **NON_NEGATIVE),
    _p('effort_timeout_s', WATCHDOG_TIMEOUT_S, 'watchdog: with no valid effort for this long '
       "(s of the simulator's own running time: a stall of its own is not the controller's "
       'silence; at least 2 periods) the wall-time simulator integrates safe_effort '
       'until an effort comes; in lockstep, which waits for each effort, it only reports the '
       'stall', read_only=True, **POSITIVE, high=60.0, relation=AtLeastPeriods('rate_hz')),
    _p('safe_effort', 'zero', 'effort integrated after effort_timeout_s: zero, or hold (the '
       'last effort received, kept)', read_only=True, choices=SAFE_EFFORTS),
    _p('plant_scale', 1.0, "the simulated plant's physical parameters times this while the "
       "controller's model stays nominal: a model mismatch (two_link: a1..a5, a payload; "
       'benchmark: g; mems: 1 only)', read_only=True, **POSITIVE, high=100.0),
    _p('published_joints', [], "the joints of state, in order: the plant's and any others "
       "(published at 0), as a robot's joint_state_broadcaster publishes them (effort: the "
       "applied input i on the plant's joint i); empty: the plant's joints", read_only=True,
       element='string'),
    _p('command_interface', 'joint_state', 'what effort carries: joint_state (stamped, the '
       'inputs by name) or float64_multi_array (one value per input in order, unstamped, as '
       'a ros2_control JointGroupEffortController takes; wall time only)', read_only=True,
       choices=EFFORT_INTERFACES),
) + REALTIME

SCENARIO = (
    _p('description', '', 'what the scenario is, in a line'),
    _p('plant', 'benchmark', 'the plant (selects the simulator executable)', choices=PLANTS),
    _p('duration_s', 10.0, 'simulated time of a run (s)', **POSITIVE, high=1.0e5),
    _p('rms_after_s', 2.0, 'the "after adaptation" RMS is taken over t >= rms_after_s (s)',
       **NON_NEGATIVE),
    _p('settling_band', 0.01, 'settling time: half-width of the band around the reference '
       'that a settled output stays in (output unit)', **POSITIVE),
    _p('paper_rms', [0.0], "the paper's RMS error per output (0: the paper gives none)",
       **NON_NEGATIVE),
    _p('figure', '', "the paper's figure this scenario reproduces"),
)

# The recorder's defaults are those of adaptive_rbf_control.recording (test_faults.py checks
# they agree); that module is not imported here, to keep this one light for every node.
RECORDER = (
    _p('output', '', 'the MCAP file to write (missing directories are created); empty: '
       'recording_<date>-<time>.mcap in the working directory', read_only=True),
    _p('topics', ['state', 'reference', 'effort', 'controller/internals', '/clock',
                  '/parameter_events', '/diagnostics'],
       "topics to record; relative names resolve in the recorder's namespace", read_only=True),
    _p('chunk_size', 256 * 1024, 'close a chunk at this many bytes: the most message data a '
       'SIGKILL can lose', read_only=True, low=1024, high=2 ** 30),
    _p('chunk_duration_s', 0.5, 'close a chunk open this long (s): with the 0.1 s graph '
       'polling, the longest span of messages a SIGKILL can lose', read_only=True, **POSITIVE,
       high=3600.0),
    _p('compression', 'auto', 'chunk compression: auto (zstd, else lz4, else none), zstd, lz4 '
       'or none', read_only=True, choices=('auto', 'zstd', 'lz4', 'none')),
    _p('fsync', True, 'fsync after every finished chunk (true) or only on close (false)',
       read_only=True),
    _p('overwrite', False, 'replace an existing output file', read_only=True),
    _p('discovery_timeout_s', 5.0, "how long to wait for the topics' publishers and the nodes' "
       'parameter services before reporting them missing (s)', read_only=True, **NON_NEGATIVE,
       high=3600.0),
    _p('qos_depth', 1000, 'keep-last depth of the subscriptions (messages buffered while the '
       'recorder is busy)', read_only=True, low=1, high=1000000),
    _p('record_parameters', True, "write every node's parameters as metadata records",
       read_only=True),
) + _realtime(0, "normal by default; under load one below the loop's (e.g. 40) keeps every "
              'message where the cores have room beside the loop (README, "Real time")')

TABLES = {'controller': CONTROLLER, 'reference': REFERENCE, 'simulator': SIMULATOR,
          'scenario': SCENARIO, 'recorder': RECORDER}


def defaults(table: Sequence[ParameterSpec]) -> dict:
    """Return ``{name: default}`` for a table."""
    return {spec.name: spec.default for spec in table}


def law_table(law: str, table: Sequence[ParameterSpec] = CONTROLLER) -> tuple:
    """
    Return the parameters of a controller of ``law``: the common ones and the law's own.

    Raises
    ------
    ValueError
        If ``law`` is not one of :data:`LAWS`.

    """
    if law not in LAWS:
        raise ValueError('law must be one of %s (got %r)' % (', '.join(LAWS), law))
    return tuple(spec for spec in table if spec.laws is None or law in spec.laws)


def law_of(table: Sequence[ParameterSpec], values: Mapping[str, Any]) -> Optional[str]:
    """Return the law ``values`` select in ``table`` (None for a table without laws)."""
    specs = {spec.name: spec for spec in table}
    if not any(spec.laws for spec in table) or 'law' not in specs:
        return None
    return values.get('law', specs['law'].default)


def foreign(table: Sequence[ParameterSpec], names: Iterable[str], law: str) -> Optional[str]:
    """
    Return why ``names`` that belong to other laws than ``law`` are refused, or None.

    The message names each such key with its laws, and the parameters ``law`` has.
    """
    others = {}
    for spec in table:
        if spec.name in names and spec.laws is not None and law not in spec.laws:
            others.setdefault(', '.join(spec.laws), []).append(spec.name)
    if not others:
        return None
    parts = ['%s: %s of law %s' % (', '.join(sorted(keys)),
                                   'a parameter' if len(keys) == 1 else 'parameters', laws)
             for laws, keys in sorted(others.items())]
    return '%s, not of law %s (the law of this controller); law %s has: %s' % (
        '; '.join(parts), law, law, ', '.join(sorted(s.name for s in law_table(law, table))))


def check_relations(table: Sequence[ParameterSpec], values: Mapping[str, Any]) -> None:
    """
    Check the cross-field rules of ``table`` on a whole set of ``values``.

    Raises
    ------
    RelationError
        ``<name>: <reason>`` for the first parameter whose rule the values break.

    """
    for spec in table:
        if spec.relation is not None and spec.name in values:
            reason = spec.relation.reason(values[spec.name], values)
            if reason is not None:
                raise RelationError(spec.name, reason)


def validate(table: Sequence[ParameterSpec], values: Mapping[str, Any],
             where: str = '') -> dict:
    """
    Check ``values`` against ``table`` and return them merged over the defaults.

    Parameters
    ----------
    table : sequence of ParameterSpec
        The node's parameter table (for the controller, every law's: the values' ``law``
        selects its own, :func:`law_table`).
    values : mapping
        Flat ``{name: value}`` (nested YAML groups joined with dots, see :func:`flatten`).
    where : str
        Where the values come from (a file and section), put in front of every error.

    Returns
    -------
    dict
        The values over the defaults of the parameters of the selected law only.

    Raises
    ------
    ValueError
        On an unknown name (listing the known ones), a name of another law (naming its law),
        a value out of range, or a set of values that breaks a cross-field rule, with the
        reason that says what is allowed.

    """
    specs = {spec.name: spec for spec in table}
    prefix = where + ': ' if where else ''
    unknown = sorted(set(values) - set(specs))
    if unknown:
        raise ValueError('%sunknown parameter%s %s; known: %s' % (
            prefix, 's' if len(unknown) > 1 else '', ', '.join(unknown),
            ', '.join(sorted(specs))))
    law = law_of(table, values)
    if law is not None:
        try:
            law = specs['law'].check(law)
        except ValueError as error:
            raise ValueError(prefix + str(error)) from None
        refused = foreign(table, values, law)
        if refused is not None:
            raise ValueError(prefix + refused)
        table = law_table(law, table)
    merged = defaults(table)
    for name, value in values.items():
        try:
            merged[name] = specs[name].check(value)
        except ValueError as error:
            raise ValueError(prefix + str(error)) from None
    try:
        check_relations(table, merged)
    except RelationError as error:
        raise ValueError(prefix + str(error)) from None
    return merged


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict:
    """Join nested YAML groups with dots, as ROS does for ``rbf: {neurons: 30}``."""
    flat = {}
    for key, value in tree.items():
        name = prefix + str(key)
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def markdown_table() -> str:
    """Return every node's parameters as the Markdown table the README shows (laws named)."""
    lines = ['| node | parameter | type | default | allowed | read-only | what |',
             '|---|---|---|---|---|---|---|']
    for node, table in TABLES.items():
        for spec in table:
            lines.append('| %s | `%s` | %s | `%s` | %s | %s | %s |' % (
                node if spec.laws is None else '%s (%s)' % (node, ', '.join(spec.laws)),
                spec.name, spec.kind, spec.default, spec.allowed(),
                'yes' if spec.read_only else '', spec.description.replace('|', '/')))
    return '\n'.join(lines)


if __name__ == '__main__':
    print(markdown_table())
