"""
QoS profiles as rosbag2 writes them in a channel's ``offered_qos_profiles`` metadata.

A :class:`QosProfile` is one publisher's offered QoS in rmw's policy names; the YAML text is
rosbag2's (metadata version 9)::

    text = qos_profiles_to_yaml([QosProfile(), QosProfile(durability='transient_local')])
    assert qos_profiles_from_yaml(text)[1].durability == 'transient_local'
    request = adapted_request(offers)   # what a recorder subscribes with
"""

from dataclasses import dataclass, replace
from typing import List, Mapping, Sequence

from adaptive_rbf_control.timebase import NS_PER_S
import yaml

# rmw's RMW_DURATION_INFINITE, the value rosbag2 writes for an unset deadline/lifespan/lease.
INFINITE_NS = 2 ** 63 - 1

HISTORY_POLICIES = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY_POLICIES = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY_POLICIES = ('system_default', 'transient_local', 'volatile', 'unknown',
                       'best_available')
LIVELINESS_POLICIES = ('system_default', 'automatic', 'manual_by_topic', 'unknown',
                       'best_available')


@dataclass(frozen=True)
class QosProfile:
    """
    One offered QoS profile, in the words rosbag2 (metadata version 9) writes it.

    Attributes
    ----------
    history, reliability, durability, liveliness : str
        rmw policy names (``keep_last``, ``reliable``, ``volatile``, ``automatic``, ...).
    depth : int
        History depth (0 when the middleware does not report it).
    deadline_ns, lifespan_ns, liveliness_lease_duration_ns : int
        Durations in nanoseconds; :data:`INFINITE_NS` means unset.
    avoid_ros_namespace_conventions : bool
        As in rmw_qos_profile_t.

    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for name, allowed in (('history', HISTORY_POLICIES),
                              ('reliability', RELIABILITY_POLICIES),
                              ('durability', DURABILITY_POLICIES),
                              ('liveliness', LIVELINESS_POLICIES)):
            if getattr(self, name) not in allowed:
                raise ValueError('%s must be one of %s (got %r)' % (
                    name, ', '.join(allowed), getattr(self, name)))
        for name in ('depth', 'deadline_ns', 'lifespan_ns', 'liveliness_lease_duration_ns'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError('%s must be an integer >= 0 (got %r)' % (name, value))

    def to_yaml_node(self) -> dict:
        """Return the mapping rosbag2 writes for one profile, keys in its order."""
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': _duration_node(self.deadline_ns),
            'lifespan': _duration_node(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': _duration_node(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_yaml_node(cls, node: Mapping) -> 'QosProfile':
        """Build a profile from one element of an ``offered_qos_profiles`` list."""
        def duration(key: str) -> int:
            return int(node[key]['sec']) * NS_PER_S + int(node[key]['nsec'])
        return cls(history=str(node['history']), depth=int(node['depth']),
                   reliability=str(node['reliability']), durability=str(node['durability']),
                   deadline_ns=duration('deadline'), lifespan_ns=duration('lifespan'),
                   liveliness=str(node['liveliness']),
                   liveliness_lease_duration_ns=duration('liveliness_lease_duration'),
                   avoid_ros_namespace_conventions=bool(node['avoid_ros_namespace_conventions']))

    @classmethod
    def from_rclpy(cls, qos) -> 'QosProfile':
        """Convert an rclpy QoS profile (as the graph reports a publisher's) to this form."""
        return cls(
            history=qos.history.name.lower(), depth=int(qos.depth),
            reliability=qos.reliability.name.lower(), durability=qos.durability.name.lower(),
            deadline_ns=int(qos.deadline.nanoseconds), lifespan_ns=int(qos.lifespan.nanoseconds),
            liveliness=qos.liveliness.name.lower(),
            liveliness_lease_duration_ns=int(qos.liveliness_lease_duration.nanoseconds),
            avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))


def adapted_request(offers: Sequence[QosProfile], depth: int = 10) -> QosProfile:
    """
    Return a keep-last request that matches every offer: rosbag2's adapt_request_to_offers.

    Reliable only when every publisher offers reliable, transient local only when every one
    offers it; best effort and volatile otherwise (and with no offers).
    """
    def every(name: str, value: str) -> bool:
        return bool(offers) and all(getattr(offer, name) == value for offer in offers)
    return QosProfile(history='keep_last', depth=depth,
                      reliability='reliable' if every('reliability', 'reliable')
                      else 'best_effort',
                      durability='transient_local' if every('durability', 'transient_local')
                      else 'volatile')


def playback_profile(offers: Sequence[QosProfile], depth: int = 1000) -> QosProfile:
    """
    Return the QoS ``replay play`` publishes a topic with, from the recorded offers.

    Reliable unless every recorded offer was best effort; transient local when every one was.
    """
    best_effort = bool(offers) and all(o.reliability == 'best_effort' for o in offers)
    return replace(adapted_request(offers, depth),
                   reliability='best_effort' if best_effort else 'reliable')


def to_rclpy(profile: QosProfile):
    """
    Return the rclpy QoSProfile of ``profile``'s history, depth, reliability and durability.

    Imports rclpy: for the nodes and ``replay play``, never called by the ROS-free parts.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy[profile.history.upper()], depth=profile.depth,
                      reliability=ReliabilityPolicy[profile.reliability.upper()],
                      durability=DurabilityPolicy[profile.durability.upper()])


def _duration_node(nanoseconds: int) -> dict:
    sec, nsec = divmod(nanoseconds, NS_PER_S)
    return {'sec': sec, 'nsec': nsec}


def dump_yaml(node) -> str:
    """Return ``node`` as YAML the way yaml-cpp's Dump (rosbag2's) writes it: block style."""
    return yaml.safe_dump(node, default_flow_style=False, sort_keys=False).rstrip('\n')


def qos_profiles_to_yaml(profiles: Sequence[QosProfile]) -> str:
    """Return the ``offered_qos_profiles`` channel metadata text for ``profiles``."""
    return dump_yaml([profile.to_yaml_node() for profile in profiles])


def qos_profiles_from_yaml(text: str) -> List[QosProfile]:
    """Parse ``offered_qos_profiles`` channel metadata text (empty text: no profiles)."""
    if not text.strip():
        return []
    return [QosProfile.from_yaml_node(node) for node in yaml.safe_load(text) or []]
