"""
Output disturbances of Section 4.2 (Figs. 5 and 7) and their configuration.

The paper applies "an output disturbance of magnitude 0.2 at t = 20 s" and "a sinusoidal
output disturbance of magnitude 0.1 for 0.3 s" without defining them further. Here an output
disturbance displaces the plant's output state (`PlantModel.output_index`): the simulator adds
magnitude * (profile(t_k) - profile(t_{k-1})) to that state at every controller tick t_k, so
the output follows the plant's own dynamics plus the disturbance d(t) = magnitude * profile(t).
The rest of the physical state is left alone (for the MEMS, gap'' of (45) changes with the gap
through the spring, as it physically would).
"""

from abc import ABC, abstractmethod
from collections.abc import Mapping
import dataclasses
from dataclasses import dataclass, field
import math
from types import MappingProxyType
from typing import ClassVar, Sequence, Union

from adaptive_rbf_control.timebase import NS_PER_S
from plant_sims.base import finite_number

Magnitude = Union[float, tuple[float, ...]]


def _magnitude(owner: str, value: object) -> Magnitude:
    """Check a magnitude: a finite number, or a non-empty sequence of them (one per output)."""
    if hasattr(value, '__iter__') and not isinstance(value, (str, bytes)):
        value = list(value)
        if not value:
            raise ValueError(f'{owner}: magnitude must be a finite number or a non-empty list '
                             'of finite numbers, one per output (got [])')
        return tuple(finite_number(owner, f'magnitude[{i}]', v) for i, v in enumerate(value))
    return finite_number(owner, 'magnitude (a number, or a list with one per output)', value)


def _to_ns(seconds: float) -> int:
    """Convert seconds to the nearest integer nanosecond (the simulator's time base)."""
    return round(seconds * NS_PER_S)


class OutputDisturbance(ABC):
    """
    A disturbance d(t) = magnitude * profile(t) of the plant's output state(s).

    Attributes
    ----------
    kind : str
        Name used by `parse_disturbances`.
    magnitude : float or tuple of float
        One value for every output, or one per output (e.g. (0.1, 0.0) disturbs only the
        first joint of the two-link arm).

    """

    kind: ClassVar[str]
    magnitude: Magnitude

    @abstractmethod
    def profile(self, t_ns: int) -> float:
        """Return d(t) / magnitude at time `t_ns` (integer nanoseconds)."""

    def magnitudes(self, n_outputs: int) -> tuple[float, ...]:
        """
        Return the magnitude of each of `n_outputs` outputs (a scalar applies to all).

        Raises
        ------
        ValueError
            If a per-output magnitude has a length other than `n_outputs`.

        """
        if isinstance(self.magnitude, tuple):
            if len(self.magnitude) != n_outputs:
                raise ValueError(
                    f'{self.kind} disturbance: magnitude has {len(self.magnitude)} entries but '
                    f'the plant has {n_outputs} outputs; give one number or one per output')
            return self.magnitude
        return (self.magnitude,) * n_outputs


@dataclass(frozen=True)
class StepDisturbance(OutputDisturbance):
    """
    A one-time displacement of the output state by `magnitude` at `time_s` (Fig. 5).

    profile(t) = 0 before `time_s` and 1 from it on: the jump is applied once, at the first
    controller tick t_k >= time_s (time_s = 0 displaces the initial state).

    Parameters
    ----------
    time_s : float
        When (s), finite and >= 0.
    magnitude : float or sequence of float
        Displacement, in the output's units; one value, or one per output.

    """

    kind: ClassVar[str] = 'step'
    time_s: float
    magnitude: Magnitude
    _time_ns: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        time_s = finite_number('step disturbance', 'time_s', self.time_s)
        if time_s < 0.0:
            raise ValueError(f'step disturbance: time_s must be >= 0 (got {time_s})')
        object.__setattr__(self, 'time_s', time_s)
        object.__setattr__(self, 'magnitude', _magnitude('step disturbance', self.magnitude))
        object.__setattr__(self, '_time_ns', _to_ns(time_s))

    def profile(self, t_ns: int) -> float:
        """Return 0 before `time_s`, 1 from it on."""
        return 1.0 if t_ns >= self._time_ns else 0.0


@dataclass(frozen=True)
class SineDisturbance(OutputDisturbance):
    """
    The output state displaced by d(t) = a sin(2 pi f (t - start)) during a window (Fig. 7).

    Parameters
    ----------
    start_s : float
        Start of the window (s), finite and >= 0.
    duration_s : float
        Length of the window (s), finite and > 0 (the paper: 0.3 s).
    magnitude : float or sequence of float
        Amplitude a, in the output's units; one value, or one per output (the paper: 0.1).
    frequency_hz : float
        f (Hz), finite and > 0; the paper does not give it.

    Notes
    -----
    profile(t) = 0 up to `start_s`, sin(2 pi f (t - start)) in the window and, after it, the
    value at the window's end: no jump is applied outside the window. When f * duration is a
    multiple of 1/2 the sine ends at zero and the displacement it leaves is nil; otherwise the
    output is left displaced by d(start + duration) and the plant's dynamics take it from there.

    """

    kind: ClassVar[str] = 'sine'
    start_s: float
    duration_s: float
    magnitude: Magnitude
    frequency_hz: float
    _start_ns: int = field(init=False, repr=False, compare=False)
    _end_ns: int = field(init=False, repr=False, compare=False)
    _omega_per_ns: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        owner = 'sine disturbance'
        start_s = finite_number(owner, 'start_s', self.start_s)
        if start_s < 0.0:
            raise ValueError(f'{owner}: start_s must be >= 0 (got {start_s})')
        duration_s = finite_number(owner, 'duration_s', self.duration_s, positive=True)
        frequency_hz = finite_number(owner, 'frequency_hz', self.frequency_hz, positive=True)
        object.__setattr__(self, 'start_s', start_s)
        object.__setattr__(self, 'duration_s', duration_s)
        object.__setattr__(self, 'frequency_hz', frequency_hz)
        object.__setattr__(self, 'magnitude', _magnitude(owner, self.magnitude))
        object.__setattr__(self, '_start_ns', _to_ns(start_s))
        object.__setattr__(self, '_end_ns', _to_ns(start_s + duration_s))
        object.__setattr__(self, '_omega_per_ns', 2.0 * math.pi * frequency_hz / NS_PER_S)

    def profile(self, t_ns: int) -> float:
        """Return sin(2 pi f (t - start)) in the window, 0 before, the end value after."""
        if t_ns <= self._start_ns:
            return 0.0
        return math.sin(self._omega_per_ns * (min(t_ns, self._end_ns) - self._start_ns))


#: Disturbance classes by the 'kind' that `parse_disturbances` reads.
DISTURBANCE_KINDS: Mapping[str, type] = MappingProxyType({
    StepDisturbance.kind: StepDisturbance,
    SineDisturbance.kind: SineDisturbance,
})


def parse_disturbances(specs: Sequence[Mapping[str, object]]) -> tuple[OutputDisturbance, ...]:
    """
    Build disturbances from configuration entries.

    Parameters
    ----------
    specs : sequence of mapping
        One mapping per disturbance with a 'kind' and that kind's parameters, e.g.
        ``[{'kind': 'step', 'time_s': 20.0, 'magnitude': 0.2},
        {'kind': 'sine', 'start_s': 20.0, 'duration_s': 0.3, 'magnitude': 0.1,
        'frequency_hz': 5.0}]``.

    Returns
    -------
    tuple of OutputDisturbance

    Raises
    ------
    ValueError
        Naming the entry and the unknown kind, the unknown or missing key, or the bad value,
        with what is allowed.

    """
    if isinstance(specs, (str, bytes, Mapping)) or not isinstance(specs, Sequence):
        raise ValueError(f'disturbances must be a list of mappings (got {specs!r})')
    kinds = ', '.join(repr(k) for k in sorted(DISTURBANCE_KINDS))
    parsed = []
    for index, spec in enumerate(specs):
        where = f'disturbances[{index}]'
        if not isinstance(spec, Mapping):
            raise ValueError(f'{where} must be a mapping with a kind ({kinds}) and its '
                             f'parameters (got {spec!r})')
        if 'kind' not in spec:
            raise ValueError(f"{where} has no 'kind'; allowed kinds: {kinds}")
        kind = spec['kind']
        if kind not in DISTURBANCE_KINDS:
            raise ValueError(f'{where}: unknown kind {kind!r}; allowed kinds: {kinds}')
        cls = DISTURBANCE_KINDS[kind]
        names = [f.name for f in dataclasses.fields(cls) if f.init]
        allowed = ', '.join(repr(k) for k in ['kind'] + names)
        for key in spec:
            if key != 'kind' and key not in names:
                raise ValueError(
                    f'{where} (kind {kind!r}): unknown key {key!r}; allowed keys: {allowed}')
        missing = [k for k in names if k not in spec]
        if missing:
            raise ValueError(
                f'{where} (kind {kind!r}): missing key(s) {", ".join(map(repr, missing))}; '
                f'required keys: {allowed}')
        try:
            parsed.append(cls(**{k: spec[k] for k in names}))
        except ValueError as error:
            raise ValueError(f'{where}: {error}') from error
    return tuple(parsed)
