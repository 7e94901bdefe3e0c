"""
Scenario files: one YAML file per scenario, one ``ros__parameters`` section per node.

A scenario file is an ordinary ROS 2 parameters file, so each node can be started alone with
``--params-file`` on it::

    controller:
      ros__parameters: {law: theorem2, kv: 20.0, ...}
    reference:
      ros__parameters: {kind: sine, ...}
    siso_sim:            # or mems_sim, two_link_sim: the plant's simulator
      ros__parameters: {initial_state: [0.0, 0.0], ...}
    scenario:            # read by the scenario runner and the offline runner only
      ros__parameters: {duration_s: 10.0, ...}

:func:`load_scenario` reads such a file and validates every section against the tables of
:mod:`adaptive_rbf_control.parameters`, so the offline runner refuses what a node would refuse,
with the same reason, naming the file, the section and the key.
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence, Union

from adaptive_rbf_control import parameters
import yaml


class ConfigError(ValueError):
    """A scenario file that is missing, unparsable, or has unknown keys or bad values."""


@dataclass(frozen=True)
class Scenario:
    """
    A validated scenario: every section as a flat ``{name: value}`` over the defaults.

    Attributes
    ----------
    path : Path
        The YAML file.
    name : str
        The file's stem (``example1_f_g_unknown``), used to name runs.
    simulator_name : str
        The simulator node's section and executable (``siso_sim``, ``mems_sim``,
        ``two_link_sim``).
    controller, reference, simulator, scenario : dict
        The sections, validated.

    """

    path: Path
    name: str
    simulator_name: str
    controller: dict
    reference: dict
    simulator: dict
    scenario: dict

    @property
    def plant(self) -> str:
        """Return the plant's name (``benchmark``, ``mems`` or ``two_link``)."""
        return self.scenario['plant']


def read_yaml(path: Union[str, Path]):
    """Return the parsed YAML of ``path``, or raise ConfigError naming the file and the cause."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise ConfigError('%s: cannot read the file (%s)' % (path, error.strerror)) from None
    except UnicodeDecodeError as error:
        raise ConfigError('%s: not a text file (%s)' % (path, error.reason)) from None
    try:
        return yaml.safe_load(text)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark
        raise ConfigError('%s: not valid YAML at line %d, column %d: %s' % (
            path, mark.line + 1, mark.column + 1, error.problem)) from None
    except yaml.YAMLError as error:
        raise ConfigError('%s: not valid YAML: %s' % (path, ' '.join(str(error).split())))


def _scalar_kind(value) -> str:
    return {bool: 'boolean', int: 'integer', float: 'float', str: 'string'}.get(
        type(value), type(value).__name__)


def _check_parameters(path: Path, node: str, values: dict, prefix: str = '') -> None:
    """Refuse what rcl's parser refuses in a ``ros__parameters`` mapping: mixed lists."""
    for key, value in values.items():
        name = prefix + str(key)
        if isinstance(value, dict):
            _check_parameters(path, node, value, name + '.')
        elif isinstance(value, list) and len({_scalar_kind(v) for v in value}) > 1:
            raise ConfigError('%s: %s: %s: a list must hold values of one type (all booleans, '
                              'integers, floats or strings; write 1.0 for a float) (got %r)'
                              % (path, node, name, value))


def _check_sections(path: Path, tree: dict, prefix: str = '') -> None:
    """Check ``<namespace>: <node>: ros__parameters: {...}`` levels as rcl reads them."""
    for key, body in tree.items():
        name = prefix + str(key)
        if key == 'ros__parameters':
            if not isinstance(body, dict):
                raise ConfigError('%s: %s: ros__parameters must be a mapping of parameter '
                                  'names to values (got %r)' % (path, prefix.rstrip('/'), body))
            _check_parameters(path, prefix.rstrip('/'), body)
        elif isinstance(body, dict):
            _check_sections(path, body, name + '/')
        elif prefix:
            raise ConfigError('%s: %s: %s = %r is outside "ros__parameters:"; write '
                              '"%s: ros__parameters: {%s: ...}"' % (
                                  path, prefix.rstrip('/'), key, body, prefix.rstrip('/'), key))
        else:
            raise ConfigError('%s: %s must be a mapping holding "ros__parameters: {...}" '
                              '(got %r)' % (path, name, body))


def check_parameter_files(argv: Sequence[str]) -> None:
    """
    Raise ConfigError if a ``--params-file`` of the command line is not a parameters file.

    rcl reads these files in ``rclpy.init`` and fails with an exception that names neither the
    key nor, in words, the cause; the nodes call this first, to stop with one line instead. It
    refuses a file that cannot be read, is not YAML, is not a mapping of node sections, has a
    section without ``ros__parameters`` or a list of mixed types (what rcl refuses).
    """
    tokens = list(argv)
    for token, following in zip(tokens, tokens[1:]):
        if token == '--params-file':
            path = Path(following)
            tree = read_yaml(path)
            if tree is None:
                continue  # an empty file sets nothing, for rcl too
            if not isinstance(tree, dict):
                raise ConfigError('%s: expected sections "<node>: ros__parameters: {...}" '
                                  '(got %r)' % (path, tree))
            _check_sections(path, tree)


def read_sections(path: Union[str, Path]) -> dict:
    """Return ``{section: flat parameters}`` of a ROS 2 parameters file, or raise ConfigError."""
    path = Path(path)
    tree = read_yaml(path)
    if not isinstance(tree, dict):
        raise ConfigError('%s: expected sections "<node>: ros__parameters: {...}"' % path)
    sections = {}
    for node, body in tree.items():
        if not isinstance(body, dict) or set(body) != {'ros__parameters'} \
                or not isinstance(body['ros__parameters'], dict):
            raise ConfigError('%s: section %r must hold exactly one mapping, '
                              '"ros__parameters"' % (path, node))
        sections[str(node)] = parameters.flatten(body['ros__parameters'])
    return sections


def load_scenario(path: Union[str, Path]) -> Scenario:
    """
    Read and validate a scenario file.

    Raises
    ------
    ConfigError
        With a one-line message naming the file, the section and the key.

    """
    path = Path(path)
    sections = read_sections(path)
    try:
        scenario = parameters.validate(parameters.SCENARIO, sections.pop('scenario', {}),
                                       '%s [scenario]' % path)
        plant = scenario['plant']
        simulator_name = parameters.SIMULATORS[plant]
        controller = parameters.validate(parameters.CONTROLLER, sections.pop('controller', {}),
                                         '%s [controller]' % path)
        reference = parameters.validate(parameters.REFERENCE, sections.pop('reference', {}),
                                        '%s [reference]' % path)
        simulator = parameters.validate(parameters.SIMULATOR,
                                        sections.pop(simulator_name, {}),
                                        '%s [%s]' % (path, simulator_name))
    except ValueError as error:
        raise ConfigError(str(error)) from None
    for section, plant_of in (('controller', controller['plant']),
                              ('reference', reference['plant'])):
        if plant_of != plant:
            raise ConfigError('%s [%s]: plant is %r but the scenario is for %r' % (
                path, section, plant_of, plant))
    if sections:
        raise ConfigError('%s: unknown section%s %s; a %s scenario has controller, reference, '
                          '%s and scenario' % (path, 's' if len(sections) > 1 else '',
                                               ', '.join(sorted(sections)), plant,
                                               simulator_name))
    return Scenario(path=path, name=path.stem, simulator_name=simulator_name,
                    controller=controller, reference=reference, simulator=simulator,
                    scenario=scenario)


def scenario_dir() -> Path:
    """Return the directory of the scenario files: the source tree's, else the installed one."""
    source = Path(__file__).resolve().parents[1] / 'config'
    if source.is_dir():
        return source
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('adaptive_rbf_control')) / 'config'


def scenario_files() -> list:
    """Return every scenario file (``config/*.yaml``), sorted by name."""
    return sorted(scenario_dir().glob('*.yaml'))
