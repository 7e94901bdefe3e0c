"""
Message definitions and type hashes of the recorded types, from the installed interfaces.

A schema of the ``ros2`` profile holds a type's "full text": its ``.msg`` followed by the text
of every type it depends on (rosbag2's LocalMessageDefinitionSource); the channel holds the
type's ``RIHS01_...`` hash from its ``.json`` description::

    definitions = MessageDefinitions()
    text = definitions.full_text('sensor_msgs/msg/JointState')
    digest = definitions.type_hash('sensor_msgs/msg/JointState')
"""

import json
import os
from pathlib import Path
import re
import sys
from typing import Callable, Dict, List, Optional, Tuple

DEFINITION_SEPARATOR = '=' * 80

_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'))
# The field type at the start of a .msg line: "pkg/Type[] name", "Type[<=3] name", "string<=8 s".
_FIELD_TYPE = re.compile(r'^\s*([A-Za-z0-9_/]+)(?:<=\d+)?(?:\[[^\]]*\])?\s+')
_TYPE_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv|action)/)?([A-Za-z][A-Za-z0-9_]*)$')


class DefinitionNotFound(LookupError):
    """No ``.msg`` definition could be found for a message type."""


def split_type_name(type_name: str) -> Tuple[str, str, str]:
    """
    Split ``pkg/msg/Type`` (or ``pkg/Type``) into (package, interface kind, type).

    Raises
    ------
    ValueError
        If the name is not of that form.

    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise ValueError('message type must be "package/msg/Type" or "package/Type" '
                         '(got %r)' % type_name)
    return match.group(1), match.group(2) or 'msg', match.group(3)


def normalise_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/Type`` or ``pkg/msg/Type``."""
    package, kind, name = split_type_name(type_name)
    return '%s/%s/%s' % (package, kind, name)


def message_class(type_name: str):
    """Import the Python class of ``pkg/msg/Type`` (the generated message package)."""
    package, kind, name = split_type_name(type_name)
    return getattr(__import__('%s.%s' % (package, kind), fromlist=[name]), name)


def _default_share_directory(package: str) -> Path:
    """
    Find ``share/<package>`` with ament_index_python, or in this interpreter's prefix.

    The fallback covers a venv with the ROS wheels whose prefix is missing from
    ``AMENT_PREFIX_PATH``; the layout searched is the same.
    """
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError, LookupError, OSError):
        fallback = Path(sys.prefix) / 'share' / package
        if fallback.is_dir():
            return fallback
    raise DefinitionNotFound(
        'package %r is not in the ament index (AMENT_PREFIX_PATH=%r) nor in %s' % (
            package, os.environ.get('AMENT_PREFIX_PATH', ''), Path(sys.prefix) / 'share'))


def msg_dependencies(text: str, package: str) -> List[str]:
    """
    Return the non-primitive field types of a ``.msg`` text, as ``pkg/Type``, sorted.

    Unqualified types are taken to be in ``package``, as rosidl does.
    """
    found = set()
    for line in text.splitlines():
        match = _FIELD_TYPE.match(line)
        if match is None:
            continue
        name = match.group(1)
        if name in _PRIMITIVE_TYPES:
            continue
        found.add(name if '/' in name else '%s/%s' % (package, name))
    return sorted(found)


class MessageDefinitions:
    """
    Full message definition texts and type hashes from installed ``.msg``/``.json`` files.

    Parameters
    ----------
    share_directory : callable, optional
        ``package -> Path`` of its ``share`` directory; ament_index_python by default.

    """

    def __init__(self, share_directory: Optional[Callable[[str], Path]] = None) -> None:
        self._share_directory = share_directory or _default_share_directory
        self._texts: Dict[str, str] = {}
        self._full: Dict[str, str] = {}

    def _interface_path(self, type_name: str, suffix: str) -> Path:
        package, kind, name = split_type_name(type_name)
        return Path(self._share_directory(package)) / kind / (name + suffix)

    def msg_text(self, type_name: str) -> str:
        """Return the text of one ``.msg`` file (cached)."""
        key = normalise_type_name(type_name)
        if key not in self._texts:
            path = self._interface_path(key, '.msg')
            try:
                self._texts[key] = path.read_text()
            except OSError as error:
                raise DefinitionNotFound('no definition of %s: cannot read %s (%s)' % (
                    key, path, error.strerror)) from None
        return self._texts[key]

    def full_text(self, type_name: str) -> str:
        r"""
        Return the schema text of ``type_name``: its ``.msg`` and all its dependencies.

        Dependencies follow depth first, sorted by name within each type, each once, each
        introduced by ``\\n`` + 80 ``=`` + ``\\nMSG: pkg/Type\\n`` (rosbag2's full text).
        """
        key = normalise_type_name(type_name)
        if key in self._full:
            return self._full[key]
        seen = set()

        def expand(name: str, depth: int) -> str:
            if depth > 50:
                raise DefinitionNotFound('definition of %s nests deeper than 50 levels' % key)
            text = self.msg_text(name)
            parts = [text]
            for dependency in msg_dependencies(text, split_type_name(name)[0]):
                if dependency in seen:
                    continue
                seen.add(dependency)
                parts.append('\n%s\nMSG: %s\n' % (DEFINITION_SEPARATOR, dependency))
                parts.append(expand(dependency, depth + 1))
            return ''.join(parts)

        self._full[key] = expand(key, 0)
        return self._full[key]

    def type_hash(self, type_name: str) -> str:
        """Return the ``RIHS01_...`` hash from the type's ``.json`` description, or ``''``."""
        key = normalise_type_name(type_name)
        try:
            description = json.loads(self._interface_path(key, '.json').read_text())
        except (OSError, ValueError, DefinitionNotFound):
            return ''
        for entry in description.get('type_hashes', ()):
            if entry.get('type_name') == key:
                return str(entry.get('hash_string', ''))
        return ''
