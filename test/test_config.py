"""Scenario files: valid for the offline loader and for rclpy's own parameter-file parser."""

from pathlib import Path

from adaptive_rbf_control import parameters
from adaptive_rbf_control.config import ConfigError, load_scenario
import pytest
from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / 'config').glob('*.yaml'))


@pytest.mark.parametrize('path', SCENARIOS, ids=lambda p: p.stem)
def test_scenario_loads(path):
    scenario = load_scenario(path)
    assert scenario.controller['plant'] == scenario.plant
    assert scenario.controller['rate_hz'] == scenario.simulator['rate_hz']


@pytest.mark.parametrize('path', SCENARIOS, ids=lambda p: p.stem)
def test_rclpy_reads_what_the_loader_reads(path):
    """A node given --params-file gets exactly the values the offline runner uses."""
    scenario = load_scenario(path)
    for node, values in (('controller', scenario.controller), ('reference', scenario.reference),
                         (scenario.simulator_name, scenario.simulator)):
        given = parameter_dict_from_yaml_file(str(path), target_nodes=[node])
        assert given, node
        for name, parameter in given.items():
            value = parameter_value_to_python(parameter.value)
            if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
                value = list(value)
            assert values[name] == value, (node, name)


def write(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    return path


@pytest.mark.parametrize('text, words', [
    ('controller:\n  ros__parameters:\n    kvv: 20.0\n', ['[controller]', 'kvv', 'known:']),
    ('controller:\n  ros__parameters:\n    kv: fast\n', ['[controller]', 'kv', '> 0']),
    ('controller:\n  ros__parameters:\n    kv: -1.0\n', ['kv must be a finite number > 0']),
    ('controller:\n  ros__parameters:\n    law: theorem9\n', ['law', 'theorem1']),
    ('controller:\n  ros__parameters:\n    rbf: {neurons: 2.5}\n', ['rbf.neurons', 'integer']),
    ('controller:\n  kv: 20.0\n', ['controller', 'ros__parameters']),
    ('controler:\n  ros__parameters: {}\n', ['unknown section', 'controler']),
    ('controller: [\n', ['not valid YAML']),
])
def test_bad_file_names_file_section_and_key(tmp_path, text, words):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as caught:
        load_scenario(path)
    message = str(caught.value)
    assert str(path) in message
    assert '\n' not in message
    for word in words:
        assert word in message


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match='cannot read'):
        load_scenario(tmp_path / 'nope.yaml')


def test_integer_refused_for_double_as_rclpy_does():
    """YAML ``kv: 20`` is an integer: rclpy refuses it for a double, and so does the loader."""
    with pytest.raises(ValueError, match='write 20.0'):
        parameters.validate(parameters.CONTROLLER, {'kv': 20})


@pytest.mark.parametrize('table', list(parameters.TABLES.values()))
def test_defaults_pass_their_own_checks(table):
    for spec in table:
        assert spec.check(spec.default) == spec.default
        assert spec.description
