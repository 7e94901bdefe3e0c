"""
``launch/scenario.launch.py``: the launch form of every scenario, run against a stand-in API.

``launch`` and ``launch_ros`` are not installable here, so the module is loaded with minimal
stand-ins of the few names it uses (``LaunchDescription``, ``DeclareLaunchArgument``,
``OpaqueFunction``, ``LaunchConfiguration``, ``Node``) and its node list is checked for every
scenario file: the executables exist, each node gets the scenario's file and the time base.
"""

import importlib.util
from pathlib import Path
import sys
import types

from adaptive_rbf_control.parameters import REALTIME, SIMULATORS
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / 'launch' / 'scenario.launch.py'
CONFIGS = sorted((ROOT / 'config').glob('*.yaml'))
_UNSET = {'thread_priority': '', 'cpu_affinity': '', 'lock_memory': ''}


class _Recorded:
    """An action of the stand-in API: keeps what it was made with."""

    def __init__(self, *args, **kwargs) -> None:
        self.args = args
        self.kwargs = kwargs


class _LaunchConfiguration:
    """``LaunchConfiguration(name).perform(context)``: the argument's value in the context."""

    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context: dict) -> str:
        return context[self.name]


def _stand_in_modules() -> dict:
    """Return stand-ins of the launch modules scenario.launch.py imports."""
    modules = {name: types.ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.substitutions', 'launch_ros',
        'launch_ros.actions')}
    modules['launch'].LaunchDescription = _Recorded
    modules['launch.actions'].DeclareLaunchArgument = _Recorded
    modules['launch.actions'].OpaqueFunction = _Recorded
    modules['launch.substitutions'].LaunchConfiguration = _LaunchConfiguration
    modules['launch_ros.actions'].Node = _Recorded
    return modules


@pytest.fixture(scope='module')
def launch_module():
    """Load scenario.launch.py with the stand-ins in place of launch and launch_ros."""
    saved = {name: sys.modules.get(name) for name in _stand_in_modules()}
    sys.modules.update(_stand_in_modules())
    try:
        spec = importlib.util.spec_from_file_location('scenario_launch', LAUNCH_FILE)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        yield module
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


def _executables() -> set:
    """Return the console scripts setup.py installs (what ``Node(executable=...)`` names)."""
    text = (ROOT / 'setup.py').read_text()
    return {line.split('=')[0].strip().strip("'") for line in text.splitlines()
            if ' = adaptive_rbf_control.' in line or ' = plant_sims.' in line}


def test_launch_files_are_not_copies():
    """One launch file serves every scenario (``config:=``); no per-scenario wrappers."""
    assert sorted(p.name for p in (ROOT / 'launch').glob('*.launch.py')) == [
        'scenario.launch.py']


def test_arguments_and_defaults(launch_module):
    description = launch_module.generate_launch_description()
    actions = description.args[0]
    arguments = {a.args[0]: a.kwargs['default_value'] for a in actions
                 if 'default_value' in a.kwargs}
    assert arguments == {'config': 'example1_f_g_unknown.yaml', 'realtime': 'false',
                         'thread_priority': '', 'cpu_affinity': '', 'lock_memory': ''}
    assert (ROOT / 'config' / arguments['config']).is_file()


@pytest.mark.parametrize('config', CONFIGS, ids=[c.stem for c in CONFIGS])
@pytest.mark.parametrize('realtime', ['false', 'true'])
def test_scenario_nodes(launch_module, config, realtime):
    """Each scenario starts controller, reference and its plant's simulator on its file."""
    nodes = launch_module.loop_nodes({'config': str(config), 'realtime': realtime,
                                      **_UNSET})
    plant = yaml.safe_load(config.read_text())['scenario']['ros__parameters']['plant']
    by_name = {node.kwargs['name']: node.kwargs for node in nodes}
    assert set(by_name) == {'controller', 'reference', SIMULATORS[plant]}
    wall = realtime == 'true'
    for name, kwargs in by_name.items():
        assert kwargs['package'] == 'adaptive_rbf_control'
        assert kwargs['executable'] in _executables(), kwargs['executable']
        assert kwargs['parameters'][0] == str(config)
    # Lockstep at normal scheduling: FIFO nodes running flat out starve a recorder.
    lockstep = {} if wall else {'thread_priority': 0}
    assert by_name['controller']['parameters'][1] == {
        'use_sim_time': not wall, 'trigger': 'timer' if wall else 'state', **lockstep}
    assert by_name['reference']['parameters'][1] == {'use_sim_time': not wall, **lockstep}
    assert by_name[SIMULATORS[plant]]['parameters'][1] == {'lockstep': not wall, **lockstep}


@pytest.mark.parametrize('given, passed', [
    (_UNSET, {}),
    ({'thread_priority': '80', 'cpu_affinity': '[0, 1]', 'lock_memory': 'true'},
     {'thread_priority': 80, 'cpu_affinity': [0, 1], 'lock_memory': True}),
    ({**_UNSET, 'thread_priority': '0', 'cpu_affinity': '1'},
     {'thread_priority': 0, 'cpu_affinity': [1]}),
])
def test_realtime_options_reach_every_node(launch_module, given, passed):
    """The real-time options given go to the three nodes, typed as the parameters are."""
    nodes = launch_module.loop_nodes({'config': str(CONFIGS[0]), 'realtime': 'true', **given})
    for node in nodes:
        overrides = node.kwargs['parameters'][1]
        assert {k: overrides[k] for k in overrides if k in _UNSET} == passed
    specs = {spec.name: spec for spec in REALTIME}
    for name, value in passed.items():
        assert specs[name].check(value) == value


def test_config_by_name_is_found_in_the_share(launch_module, monkeypatch, tmp_path):
    """``config:=two_link.yaml`` (a bare name) is looked up under share/<pkg>/config."""
    share = tmp_path / 'share'
    monkeypatch.setattr(launch_module, 'get_package_share_directory', lambda pkg: str(share))
    monkeypatch.chdir(tmp_path)
    assert launch_module.scenario_file('two_link.yaml') == str(share / 'config' /
                                                               'two_link.yaml')


def test_the_ros2_control_stand_in_launches_in_wall_time(launch_module):
    """``config:=ros2_control/two_link.yaml realtime:=true``: the arm's nodes, timer-driven."""
    config = ROOT / 'config' / 'ros2_control' / 'two_link.yaml'
    nodes = launch_module.loop_nodes({'config': str(config), 'realtime': 'true', **_UNSET})
    by_name = {node.kwargs['name']: node.kwargs for node in nodes}
    assert set(by_name) == {'controller', 'reference', 'two_link_sim'}
    assert by_name['controller']['parameters'] == [str(config), {
        'use_sim_time': False, 'trigger': 'timer'}]
    assert by_name['two_link_sim']['parameters'] == [str(config), {'lockstep': False}]
