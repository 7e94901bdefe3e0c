"""
The names of the rosbag2 ``ros2`` profile and the metadata records a recording holds.

- the profile's names: header profile, schema and message encodings, channel metadata keys;
- the ``rosbag2`` record (key ``serialized_metadata``): the bag's metadata YAML, from
  :func:`rosbag2_metadata`;
- ``parameters`` records of our own: one node's parameters at a time, as a parameters file::

    data = parameters_record('/controller', {'kv': 20.0, 'rbf.neurons': 30}, log_time_ns)
    node, log_time_ns, values = parse_parameters_record(data)
"""

from typing import Dict, List, Mapping, Optional, Sequence, Tuple, Union

from adaptive_rbf_control.parameters import flatten
from adaptive_rbf_control.recording.qos import QosProfile
import yaml

ROS2_PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
QOS_METADATA_KEY = 'offered_qos_profiles'
TYPE_HASH_METADATA_KEY = 'topic_type_hash'
ROSBAG2_METADATA_NAME = 'rosbag2'
ROSBAG2_METADATA_KEY = 'serialized_metadata'
ROSBAG2_METADATA_VERSION = 9
STORAGE_IDENTIFIER = 'mcap'
PARAMETERS_METADATA_NAME = 'parameters'
LIBRARY = 'adaptive_rbf_control.recording'

ParameterValue = Union[bool, int, float, str, bytes, List[bool], List[int], List[float],
                       List[str]]

# rcl_interfaces/msg/ParameterValue: its type constant -> the field that holds the value.
_VALUE_FIELDS = {1: ('bool_value', bool), 2: ('integer_value', int),
                 3: ('double_value', float), 4: ('string_value', str)}
_ARRAY_FIELDS = {6: ('bool_array_value', bool), 7: ('integer_array_value', int),
                 8: ('double_array_value', float), 9: ('string_array_value', str)}
_BYTE_ARRAY = 5


TopicRow = Tuple[str, str, Sequence[QosProfile], str, int]


def rosbag2_metadata(file_name: str, topics: Sequence[TopicRow],
                     first_log_time_ns: Optional[int], last_log_time_ns: Optional[int],
                     ros_distro: str) -> dict:
    """
    Return the bag metadata rosbag2 writes (version 9) for one file.

    Parameters
    ----------
    file_name : str
        The file's name (its ``relative_file_paths``).
    topics : sequence of (name, type, offered QoS, type hash, message count)
        The recorded topics.
    first_log_time_ns, last_log_time_ns : int or None
        Times of the first and last message (None: no message).
    ros_distro : str
        Written as ``ros_distro``.

    """
    start = first_log_time_ns or 0
    duration = (last_log_time_ns or 0) - start
    count = sum(topic[4] for topic in topics)
    return {
        'version': ROSBAG2_METADATA_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': name,
                'type': type_name,
                'serialization_format': MESSAGE_ENCODING,
                'offered_qos_profiles': [q.to_yaml_node() for q in offered],
                'type_description_hash': type_hash,
            },
            'message_count': messages,
        } for name, type_name, offered, type_hash, messages in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{
            'path': file_name,
            'starting_time': {'nanoseconds_since_epoch': start},
            'duration': {'nanoseconds': duration},
            'message_count': count,
        }],
        'custom_data': {},
        'ros_distro': ros_distro,
    }


def parameter_value(value) -> Optional[ParameterValue]:
    """
    Return the Python value of an ``rcl_interfaces/msg/ParameterValue`` (None if unset).

    Works on rclpy's message class and on mcap_ros2's decoded messages alike.
    """
    kind = int(value.type)
    if kind in _VALUE_FIELDS:
        name, convert = _VALUE_FIELDS[kind]
        return convert(getattr(value, name))
    if kind in _ARRAY_FIELDS:
        name, convert = _ARRAY_FIELDS[kind]
        return [convert(v) for v in getattr(value, name)]
    if kind == _BYTE_ARRAY:
        return [int.from_bytes(b, 'little') if isinstance(b, bytes) else int(b)
                for b in value.byte_array_value]
    return None


def nest_parameters(values: Mapping[str, ParameterValue]) -> dict:
    """
    Turn dotted names (``rbf.neurons``) into nested groups, as a parameters file has them.

    A name that is both a value and a group (``a`` and ``a.b``) stays flat. The inverse is
    :func:`adaptive_rbf_control.parameters.flatten`.
    """
    tree: dict = {}
    for name in sorted(values):
        node = tree
        parts = name.split('.')
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                node = None
                break
            node = child
        if node is None or (parts[-1] in node and isinstance(node[parts[-1]], dict)):
            tree[name] = values[name]
        else:
            node[parts[-1]] = values[name]
    return tree


def parameters_record(node: str, values: Mapping[str, ParameterValue],
                      log_time_ns: int) -> Dict[str, str]:
    """
    Return the data of a ``parameters`` metadata record: one node's parameters at a time.

    Keys: ``node`` (fully qualified name), ``log_time_ns`` (when they were read, on the
    recording's clock) and ``params_file``: the values as a ROS 2 parameters file
    (``/node: {ros__parameters: {...}}``), so ``--params-file`` can start the node again with
    the configuration of the run.
    """
    values = {name: list(value) if isinstance(value, (list, tuple)) else value
              for name, value in values.items()}
    text = yaml.safe_dump({node: {'ros__parameters': nest_parameters(values)}},
                          default_flow_style=None, sort_keys=True)
    return {'node': node, 'log_time_ns': str(int(log_time_ns)), 'params_file': text}


def parse_parameters_record(data: Mapping[str, str]) -> Tuple[str, int, Dict[str, ParameterValue]]:
    """Return (node, log_time_ns, flat values) of a ``parameters`` metadata record."""
    node = data['node']
    tree = yaml.safe_load(data.get('params_file', '')) or {}
    body = tree.get(node, {}).get('ros__parameters', {}) if isinstance(tree, dict) else {}
    return node, int(data.get('log_time_ns', '0')), flatten(body)
