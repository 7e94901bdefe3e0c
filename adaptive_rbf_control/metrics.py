"""
Performance and timing metrics of recorded runs (numpy only, ROS-free).

Signals are sampled along axis 0 (time); a 2-D signal (T, m) gives one value per column.
The paper reports RMS tracking errors without saying over which window; `rms` takes the
window (``after_s``) explicitly so that the choice is stated.
"""

from typing import Sequence

import numpy as np


def _window(values: object, t: object | None, after_s: float | None) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.ndim not in (1, 2) or values.shape[0] == 0:
        raise ValueError(f'signal must be 1-D (T,) or 2-D (T, m) with T >= 1 '
                         f'(got shape {values.shape})')
    if after_s is None:
        return values
    if t is None:
        raise ValueError('after_s needs the sample times t')
    t = np.asarray(t, dtype=float)
    if t.shape != values.shape[:1]:
        raise ValueError(f't must have shape ({values.shape[0]},) (got {t.shape})')
    selected = values[t >= after_s]
    if selected.shape[0] == 0:
        raise ValueError(f'no sample at or after after_s = {after_s} (last t = {t[-1]})')
    return selected


def rms(error: object, t: object | None = None, after_s: float | None = None
        ) -> float | np.ndarray:
    """
    Root mean square of a sampled signal, sqrt(mean(e^2)).

    Parameters
    ----------
    error : array_like, shape (T,) or (T, m)
        Samples (uniform sampling assumed: each sample has the same weight).
    t : array_like, shape (T,), optional
        Sample times (s); needed with ``after_s``.
    after_s : float, optional
        Use only the samples with t >= after_s (e.g. after adaptation).

    Returns
    -------
    float or numpy.ndarray
        The RMS (per column for a 2-D signal).

    """
    window = _window(error, t, after_s)
    value = np.sqrt(np.mean(window ** 2, axis=0))
    return float(value) if np.ndim(value) == 0 else value


def peak(error: object, t: object | None = None, after_s: float | None = None
         ) -> float | np.ndarray:
    """Largest absolute value max |e| (per column), optionally only for t >= after_s."""
    window = _window(error, t, after_s)
    value = np.max(np.abs(window), axis=0)
    return float(value) if np.ndim(value) == 0 else value


def settling_time(t: object, y: object, target: float, t_event: float, band: float) -> float:
    """
    Time after an event until y enters the band |y - target| <= band for good.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times (s), increasing.
    y : array_like, shape (T,)
        Signal.
    target : float
        Value y settles to.
    t_event : float
        Time of the event (disturbance, set-point change) (s).
    band : float
        Half width of the band (absolute, > 0).

    Returns
    -------
    float
        t_s - t_event, with t_s the first sample time from which every later sample is in the
        band; 0 if y is in the band from the event on; inf if the last sample is outside.

    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.shape != t.shape:
        raise ValueError(f't and y must be 1-D of the same length (got {t.shape}, {y.shape})')
    if not (np.isfinite(band) and band > 0):
        raise ValueError(f'band must be a finite number > 0 (got {band!r})')
    start = int(np.searchsorted(t, t_event, side='left'))
    if start == t.size:
        raise ValueError(f'no sample at or after t_event = {t_event}')
    outside = np.flatnonzero(~(np.abs(y[start:] - target) <= band))
    if outside.size == 0:
        return 0.0
    last = start + int(outside[-1])
    if last == t.size - 1:
        return float('inf')
    return float(t[last + 1] - t_event)


def total_variation_rate(u: object, t: object) -> float | np.ndarray:
    """
    Total variation of the effort per second, sum |u_(k+1) - u_k| / (t_end - t_start).

    A measure of chattering: a smooth effort of amplitude a and frequency f gives 4 a f, a
    sign-switching one much more.

    Parameters
    ----------
    u : array_like, shape (T,) or (T, m)
        Effort samples.
    t : array_like, shape (T,)
        Sample times (s), T >= 2 with t_end > t_start.

    Returns
    -------
    float or numpy.ndarray
        Variation per second (per column).

    """
    u = np.asarray(u, dtype=float)
    t = np.asarray(t, dtype=float)
    if u.ndim not in (1, 2) or t.shape != u.shape[:1] or t.size < 2:
        raise ValueError(f'u must be (T,) or (T, m) and t (T,) with T >= 2 (got {u.shape}, '
                         f'{t.shape})')
    span = t[-1] - t[0]
    if not span > 0:
        raise ValueError('t must span a positive duration')
    value = np.sum(np.abs(np.diff(u, axis=0)), axis=0) / span
    return float(value) if np.ndim(value) == 0 else value


def achieved_rate(stamps: object) -> float:
    """Mean rate (Hz) of a sequence of timestamps (s): (K - 1) / (t_last - t_first)."""
    stamps = np.asarray(stamps, dtype=float)
    if stamps.ndim != 1 or stamps.size < 2:
        raise ValueError('stamps must be 1-D with at least two timestamps')
    span = stamps[-1] - stamps[0]
    if not span > 0:
        raise ValueError('stamps must span a positive duration')
    return float((stamps.size - 1) / span)


def missed_ticks(stamps: object, period: float) -> int:
    """
    Count the ticks missing from a sequence of timestamps of a nominal period.

    A gap between consecutive stamps of about k periods (rounded) counts k - 1 missed ticks;
    so does a gap that is late by more than half a period.

    Parameters
    ----------
    stamps : array_like, shape (K,)
        Timestamps (s), increasing.
    period : float
        Nominal period (s, > 0).

    Returns
    -------
    int
        Missed ticks.

    """
    stamps = np.asarray(stamps, dtype=float)
    if stamps.ndim != 1:
        raise ValueError('stamps must be 1-D')
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f'period must be a finite number > 0 (got {period!r})')
    if stamps.size < 2:
        return 0
    ticks = np.rint(np.diff(stamps) / period)
    return int(np.sum(np.maximum(ticks - 1.0, 0.0)))


def percentiles(values: object, q: Sequence[float] = (50.0, 90.0, 99.0, 99.9)
                ) -> dict[float, float]:
    """Percentiles of a sample (e.g. compute times or latencies): {q: value}."""
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.size == 0:
        raise ValueError('values must not be empty')
    levels = [float(level) for level in q]
    if not all(0.0 <= level <= 100.0 for level in levels):
        raise ValueError(f'percentile levels must be in [0, 100] (got {q!r})')
    return dict(zip(levels, (float(v) for v in np.percentile(values, levels))))
