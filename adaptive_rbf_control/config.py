"""Scenario files: one YAML file per scenario, one ``ros__parameters`` section per node.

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
from typing import Union

from adaptive_rbf_control import parameters
import yaml


class ConfigError(ValueError):
    """A scenario file that is missing, unparsable, or has unknown keys or bad values."""


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: every section as a flat ``{name: value}`` over the defaults.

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


def read_sections(path: Union[str, Path]) -> dict:
    """Return ``{section: flat parameters}`` of a ROS 2 parameters file, or raise ConfigError."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise ConfigError('%s: cannot read the file (%s)' % (path, error.strerror)) from None
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ConfigError('%s: not valid YAML: %s' % (path, ' '.join(str(error).split())))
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
    """Read and validate a scenario file.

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
