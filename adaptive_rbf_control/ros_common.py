"""
Helpers shared by the nodes: parameters, QoS, stamps, executor and main.

Every node declares its parameters from a table of :mod:`adaptive_rbf_control.parameters`
(:func:`declare_table`), so ``ros2 param describe`` shows the same description, range and
read-only flag that the offline runner checks, and a bad value in a parameters file stops the
node with one line naming the file, the key and what is allowed (:func:`run`).

The design notes are in ``docs/DESIGN.md``.
"""

import array
import os
import re
import signal
import sys
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from adaptive_rbf_control import parameters, realtime
from adaptive_rbf_control.config import check_parameter_files, ConfigError, read_sections
from adaptive_rbf_control.parameters import ParameterSpec
from adaptive_rbf_control.timebase import NS_PER_S
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Header
import yaml


#: Publishers of the loop (state, effort, reference, internals): reliable and volatile, so
#: ``ros2 topic echo`` and ``ros2 bag record`` subscribe with their defaults. A keep-last
#: writer overwrites what a slow reliable reader (a recorder) has not taken yet, so the queue
#: is 100 deep (at 1 kHz, 0.1 s of a reader's stall); the loop's own readers keep only the
#: latest message, so the depth adds no latency.
PUBLISHER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
#: Subscriptions of the loop: the latest message wins (an old state is worth nothing).
LATEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: /clock publisher: reliable keep-last 10, the default QoS; rclpy's time source subscribes
#: best effort, which a reliable publisher serves too.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

#: How long one ``spin_once`` may wait: the latency of a stop signal.
SPIN_TIMEOUT_S = 0.1
#: The environment variable that selects the executor (for comparisons).
EXECUTOR_VARIABLE = 'ADAPTIVE_RBF_EXECUTOR'
#: Its values: rclpy's EventsExecutor (default), SingleThreadedExecutor, MultiThreadedExecutor.
EXECUTORS = ('events', 'single', 'multi')

# The ROS types of the arrays whose default is empty (ParameterSpec.element).
_ARRAY_TYPES = {'int_array': Parameter.Type.INTEGER_ARRAY,
                'double_array': Parameter.Type.DOUBLE_ARRAY,
                'string_array': Parameter.Type.STRING_ARRAY}

# Parameters rclpy declares itself, allowed in a parameters file beside a node's own.
_RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')


def steady_clock() -> Clock:
    """Return a monotonic clock for timers that must run in wall time even with sim time."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def to_ns(stamp: Time) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """
    Return the ``ParameterDescriptor`` of a parameter table entry.

    The description, the read-only flag and, in words, what is allowed; a numeric range when
    the table gives both bounds of a scalar (ROS ranges are inclusive: an exclusive lower bound
    is checked by the node's own callback).
    """
    result = ParameterDescriptor(description=spec.description, read_only=spec.read_only,
                                 additional_constraints=spec.allowed())
    if spec.low is not None and spec.high is not None:
        if spec.kind == 'double':
            result.floating_point_range = [FloatingPointRange(
                from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
        elif spec.kind == 'int':
            result.integer_range = [IntegerRange(
                from_value=int(spec.low), to_value=int(spec.high), step=1)]
    return result


def _file_section(node: Node, sections: Mapping[str, dict]) -> dict:
    """Return the parameters a parameters file gives this node (its own section and ``/**``)."""
    name = node.get_name()
    full = node.get_fully_qualified_name()
    merged: dict = {}
    for key in ('/**', name, full, full.lstrip('/')):
        merged.update(sections.get(key, {}))
    return merged


class ParameterSources:
    """
    Where a node's parameter values come from, to name the file (or the command line) in errors.

    Parameters
    ----------
    node : Node
        The node (its name selects the file sections).
    argv : sequence of str, optional
        The command line (default ``sys.argv``); as in ROS, the last ``--params-file`` or
        ``-p name:=value`` that sets a key wins.

    """

    def __init__(self, node: Node, argv: Optional[Sequence[str]]) -> None:
        tokens = list(sys.argv if argv is None else argv)
        self.files: Dict[str, dict] = {}
        self._last: Dict[str, Tuple[str, object]] = {}
        for token, following in zip(tokens, tokens[1:]):
            if token == '--params-file':
                try:
                    given = _file_section(node, read_sections(following))
                except ConfigError:
                    given = {}  # rclpy read it; a form the scenario reader refuses names nothing
                self.files[following] = given
                for key, value in given.items():
                    self._last[key] = (following, value)
            elif token in ('-p', '--param') and ':=' in following:
                key, _, text = following.partition(':=')
                try:
                    value = yaml.safe_load(text)
                except yaml.YAMLError:
                    value = text
                self._last[key] = ('command line', value)

    def keys(self) -> List[str]:
        """Return every key the files and the command line give."""
        return list(self._last)

    def where(self, key: str) -> str:
        """Return the file (or ``command line``) that sets ``key``."""
        return self._last.get(key, ('command line', None))[0]

    def value(self, key: str) -> object:
        """Return the value given to ``key``."""
        return self._last.get(key, (None, '<unknown>'))[1]

    @property
    def label(self) -> str:
        """Return the parameters files, for an error that no single key caused."""
        return ', '.join(self.files) or 'command line'


def _reason(spec: ParameterSpec, value: object) -> str:
    """Say what is wrong with ``value`` for ``spec`` and what is allowed, without the name."""
    hint = ''
    if spec.kind.startswith('double') and not isinstance(value, bool) and (
            isinstance(value, int) or (isinstance(value, (list, tuple)) and value
                                       and all(isinstance(v, int) for v in value))):
        hint = ': integers are not doubles in ROS, write e.g. 20.0 for 20'
    return 'must be %s (got %r%s)' % (spec.allowed(), value, hint)


def declare_table(node: Node, table: Sequence[ParameterSpec],
                  argv: Optional[Sequence[str]] = None) -> Tuple[dict, ParameterSources]:
    """
    Declare the parameters of ``table`` on ``node`` and return the values and a locator.

    For a table of several laws (the controller's) the ``law`` parameter is declared first
    and then only the parameters of that law (:func:`parameters.law_table`).

    Parameters
    ----------
    node : Node
        The node.
    table : sequence of ParameterSpec
        Its parameter table.
    argv : sequence of str, optional
        The command line (default ``sys.argv``), to name the parameters file in errors.

    Returns
    -------
    values : dict
        ``{name: value}``, checked by the table (lists for arrays).
    sources : ParameterSources
        Where the values came from (``sources.where(key)``, ``sources.label``), for errors.

    Raises
    ------
    ConfigError
        ``<file>: <key>: <reason>`` for a value of the wrong type or out of range, a key the
        node does not have, a key of another law, or values that break a cross-field rule
        (the messages of :func:`parameters.validate`).

    """
    sources = ParameterSources(node, argv)
    specs = {spec.name: spec for spec in table}
    values = {}
    own = table
    if parameters.law_of(table, {}) is not None:
        values.update(_declare(node, sources, (specs['law'],)))
        own = parameters.law_table(values['law'], table)
    for path, given in sources.files.items():
        unknown = sorted(set(given) - set(specs) - set(_RCLPY_PARAMETERS))
        unknown = [k for k in unknown if not k.startswith('qos_overrides.')]
        if unknown:
            raise ConfigError('%s: %s: unknown parameter of %s; known: %s' % (
                path, ', '.join(unknown), node.get_name(),
                ', '.join(sorted(spec.name for spec in own))))
    if values:
        refused = parameters.foreign(table, sources.keys(), values['law'])
        if refused is not None:
            first = next(k for k in sorted(sources.keys())
                         if parameters.foreign(table, [k], values['law']))
            raise ConfigError('%s: %s' % (sources.where(first), refused))
        table = [spec for spec in own if spec.name != 'law']
    values.update(_declare(node, sources, table))
    try:
        parameters.check_relations(table, values)
    except parameters.RelationError as error:
        raise ConfigError('%s: %s' % (sources.where(error.name), error)) from None
    return values, sources


def _declare(node: Node, sources: ParameterSources, table: Sequence[ParameterSpec]) -> dict:
    """Declare ``table``'s parameters; return their values checked, or raise ConfigError."""
    for spec in table:
        try:
            if spec.element is None:
                node.declare_parameter(spec.name, spec.default, descriptor(spec))
            else:
                _declare_empty_array(node, spec)
        except ParameterException:
            raise ConfigError('%s: %s: %s' % (sources.where(spec.name), spec.name,
                                              _reason(spec, sources.value(spec.name)))) from None
    values = {}
    for spec in table:
        value = node.get_parameter(spec.name).value
        try:
            values[spec.name] = spec.check(list(value) if isinstance(value, array.array)
                                           else value)
        except ValueError:
            raise ConfigError('%s: %s: %s' % (sources.where(spec.name), spec.name,
                                              _reason(spec, value))) from None
    return values


def _declare_empty_array(node: Node, spec: ParameterSpec) -> None:
    """
    Declare an array whose default is empty, typed (rclpy types an empty list as bytes).

    Declared by its type, it is unset unless given; then it is set to its default, and only
    after that made read-only.
    """
    kind = _ARRAY_TYPES[spec.kind]
    final = descriptor(spec)
    final.type = kind.value
    opened = descriptor(spec)
    opened.read_only = False
    node.declare_parameter(spec.name, kind, opened)
    try:
        node.get_parameter(spec.name)
    except ParameterUninitializedException:
        node.set_parameters([Parameter(spec.name, kind, list(spec.default))])
    node.set_descriptor(spec.name, final)


def make_executor(context: Optional[Context] = None):
    """
    Return the executor the nodes spin: the EventsExecutor by default.

    ``ADAPTIVE_RBF_EXECUTOR`` in the environment selects another, for comparisons:
    ``single`` (SingleThreadedExecutor) or ``multi`` (MultiThreadedExecutor, one thread per
    core; the nodes' callbacks share one mutually exclusive group, so it runs one at a time).

    Raises
    ------
    ValueError
        If the variable names none of :data:`EXECUTORS`.

    """
    kind = os.environ.get(EXECUTOR_VARIABLE, 'events')
    if kind not in EXECUTORS:
        raise ValueError('%s must be one of %s (got %r)' % (
            EXECUTOR_VARIABLE, ', '.join(EXECUTORS), kind))
    if kind == 'events':
        return EventsExecutor(context=context)
    if kind == 'multi':
        return MultiThreadedExecutor(context=context)
    return SingleThreadedExecutor(context=context)


class StopRequest:
    """SIGINT and SIGTERM handlers that only record the request (``requested``)."""

    def __init__(self) -> None:
        self.requested = False
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._handle)

    def _handle(self, signum, frame) -> None:
        del signum, frame
        self.requested = True


def run(node_factory: Callable[[], Node], name: str,
        args: Optional[List[str]] = None) -> int:
    """
    Run one node until SIGINT or SIGTERM and return the exit status.

    Parameters
    ----------
    node_factory : callable
        Builds the node (called after ``rclpy.init``). A ``ConfigError`` or ``ValueError``
        from it (or from :func:`make_executor`) is printed as ``<name>: <message>`` and gives
        status 1, without a traceback; so is a ``--params-file`` that cannot be read or parsed
        (:func:`adaptive_rbf_control.config.check_parameter_files`, before ``rclpy.init``).
    name : str
        The executable's name, put in front of an error.
    args : list of str, optional
        Command line for ``rclpy.init`` (default ``sys.argv``).

    Notes
    -----
    A node may define ``realtime_options`` (:class:`adaptive_rbf_control.realtime.Options`):
    they are applied to the process once the node is made, and what the system refuses is
    logged as a warning (:func:`start_realtime`). Between callbacks the garbage collector
    collects what is due (:class:`adaptive_rbf_control.realtime.Pauses`). A node may define
    ``finish()``; it is called after the last callback, while the node can still publish (the
    controller's final safe effort).

    """
    stop = StopRequest()
    try:
        check_parameter_files(sys.argv if args is None else args)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except ConfigError as error:
        print('%s: %s' % (name, error), file=sys.stderr)
        return 1
    except RuntimeError as error:  # rcl's RCLError: a command line rcl refuses
        print('%s: %s' % (name, re.sub(r', at \S+:\d+', '', str(error))), file=sys.stderr)
        return 1
    node = None
    pauses = None
    try:
        try:
            executor = make_executor()
            pauses = realtime.Pauses()
            node = node_factory()
        except ValueError as error:
            print('%s: %s' % (name, error), file=sys.stderr)
            return 1
        executor.add_node(node)
        pauses.start()
        start_realtime(node, os.environ.get(EXECUTOR_VARIABLE, 'events'))
        while not stop.requested and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            pauses.slack()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if pauses is not None:
            pauses.stop()
        if node is not None:
            finish = getattr(node, 'finish', None)
            if finish is not None and rclpy.ok():
                finish()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def start_realtime(node: Node, executor: str = 'events') -> Optional[realtime.Outcome]:
    """
    Apply the node's ``realtime_options`` to its process; log what was applied and refused.

    With an executor other than the EventsExecutor (``ADAPTIVE_RBF_EXECUTOR``, for
    comparisons) no SCHED_FIFO priority is taken: rclpy's Python wait loops keep a core busy
    (an idle controller at 1 kHz: single 45 %, multi 90 % of a core, events 9 %), which at
    FIFO priority would starve the machine. Returns the outcome, or None for a node without
    options.
    """
    options = getattr(node, 'realtime_options', None)
    if options is None:
        return None
    if executor != 'events' and options.thread_priority:
        node.get_logger().warning(
            'real time: thread_priority %d not taken with %s=%s: its wait loop keeps a core '
            'busy, which at SCHED_FIFO would starve the machine (the default, events, blocks '
            'between callbacks)' % (options.thread_priority, EXECUTOR_VARIABLE, executor))
        options = options._replace(thread_priority=0)
    outcome = realtime.apply(options)
    if outcome.applied:
        node.get_logger().info('real time: %s' % ', '.join(outcome.applied))
    warning = outcome.warning()
    if warning is not None:
        node.get_logger().warning('real time: %s' % warning)
    return outcome


def diagnostic_array(status, name: str, hardware_id: str, stamp: Time) -> DiagnosticArray:
    """Return a core's status (a :class:`adaptive_rbf_control.guards.Status`) as a message."""
    return DiagnosticArray(header=Header(stamp=stamp), status=[DiagnosticStatus(
        level=bytes([status.level]), name=name, message=status.message,
        hardware_id=hardware_id,
        values=[KeyValue(key=key, value=value) for key, value in status.entries])])


def log(node: Node, severity: str, text: str) -> None:
    """
    Log ``text`` at ``severity`` (``'info'``, ``'warning'``, ``'error'``) on a core's behalf.

    One call site per severity: rclpy refuses a call site whose severity changes.
    """
    logger = node.get_logger()
    if severity == 'info':
        logger.info(text)
    elif severity == 'warning':
        logger.warning(text)
    else:
        logger.error(text)
