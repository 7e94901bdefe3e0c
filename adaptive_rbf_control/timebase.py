"""
Time in the loop: integer nanoseconds, and the one conversion to seconds every part uses.

Stamps, periods and the offline runner's clock are integers of nanoseconds; a law sees
``seconds(t_ns)`` and ``tick_dt(...)``, computed the same way offline and in the nodes, so the
two agree number for number::

    period = period_ns(1000.0)          # 1_000_000
    dt = tick_dt(t_ns, previous_ns, period)
"""

NS_PER_S = 1_000_000_000


def period_ns(rate_hz: float) -> int:
    """Return the period of ``rate_hz`` in integer nanoseconds (time is kept in ns)."""
    return int(round(NS_PER_S / rate_hz))


def late(interval_ns: int, period_ns: int) -> bool:
    """Tell whether a tick ``interval_ns`` after the last is more than half a period late."""
    return 2 * interval_ns > 3 * period_ns


def seconds(t_ns: int) -> float:
    """Return integer nanoseconds as float seconds, the one conversion every part uses."""
    return t_ns / NS_PER_S


def tick_dt(t_ns: int, prev_t_ns, nominal_ns: int) -> float:
    """
    Return the measured dt (s) of a tick at ``t_ns`` after one at ``prev_t_ns``.

    The first tick (``prev_t_ns`` is None) uses the nominal period. Offline and in the node
    the same integer arithmetic gives the same float, so both runs agree number for number.
    """
    return (nominal_ns if prev_t_ns is None else t_ns - prev_t_ns) / NS_PER_S
