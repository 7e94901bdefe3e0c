"""
package.xml names every dependency by a key rosdep resolves on Ubuntu 24.04 / Jazzy.

``rosdep install --from-paths . -y`` fails on the first key it cannot resolve. The keys are
checked here against the lists they come from in rosdistro (``jazzy/distribution.yaml`` for ROS
packages, ``rosdep/python.yaml`` for system and pip keys), as read on 2026-12-17; and every
module the package, its launch files and its tests import is covered by a declared key.
"""

import ast
from pathlib import Path
import sys
import xml.etree.ElementTree as ElementTree

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Keys of rosdistro's jazzy/distribution.yaml (released packages) this package may use.
JAZZY_PACKAGES = frozenset((
    'ament_flake8', 'ament_index_python', 'ament_pep257', 'builtin_interfaces',
    'diagnostic_msgs', 'launch', 'launch_ros', 'rcl_interfaces', 'rclpy', 'ros2launch',
    'rosgraph_msgs', 'sensor_msgs', 'std_msgs', 'std_srvs', 'trajectory_msgs'))
#: Keys of rosdistro's rosdep/python.yaml; ``mcap-ros2-support`` is a pip rule.
ROSDEP_KEYS = frozenset((
    'mcap-ros2-support', 'python3-hypothesis', 'python3-matplotlib', 'python3-numpy',
    'python3-pytest', 'python3-scipy', 'python3-tqdm', 'python3-yaml'))
#: The key that brings an imported module, where the module's name is not the key.
MODULE_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib', 'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis', 'mcap': 'mcap-ros2-support',
    'mcap_ros2': 'mcap-ros2-support',
    # Optional chunk compression, installed by pip with mcap.
    'lz4': 'mcap-ros2-support', 'zstandard': 'mcap-ros2-support',
    'tqdm': 'python3-tqdm',
}
#: Optional modules without a rosdep key, imported only where they are asked for, and the
#: setup.py extra (and requirements.txt line) that brings them.
OPTIONAL = {'distributed': 'dask'}
OWN = ('adaptive_rbf_control', 'plant_sims', 'benchmarks')
#: Where each kind of dependency may be imported from.
RUNTIME_DIRS = ('adaptive_rbf_control', 'plant_sims', 'launch')
TEST_DIRS = ('test',)


def _dependencies() -> dict:
    """Return {tag: [key, ...]} of package.xml's dependency tags."""
    root = ElementTree.parse(ROOT / 'package.xml').getroot()
    found: dict = {}
    for element in root:
        if element.tag.endswith('depend'):
            found.setdefault(element.tag, []).append(element.text.strip())
    return found


def _imports(directories) -> set:
    """Return the top-level modules imported by the Python files under ``directories``."""
    modules = set()
    for directory in directories:
        for path in (ROOT / directory).rglob('*.py'):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    modules.update(alias.name.split('.')[0] for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                    modules.add(node.module.split('.')[0])
    local = {path.stem for directory in directories for path in (ROOT / directory).glob('*.py')}
    return {m for m in modules
            if m not in sys.stdlib_module_names and m not in OWN and m not in local}


def test_package_format_3_ament_python():
    root = ElementTree.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.find('export/build_type').text == 'ament_python'


@pytest.mark.parametrize('key', sorted({k for keys in _dependencies().values() for k in keys}))
def test_every_key_resolves_with_rosdep(key):
    assert key in JAZZY_PACKAGES | ROSDEP_KEYS, (
        '%s is neither a Jazzy package nor a rosdep key (rosdistro jazzy/distribution.yaml, '
        'rosdep/*.yaml)' % key)


@pytest.mark.parametrize('kind, directories, tags', [
    ('runtime', RUNTIME_DIRS, ('exec_depend', 'depend')),
    ('test', TEST_DIRS, ('exec_depend', 'depend', 'test_depend')),
])
def test_every_import_is_declared(kind, directories, tags):
    declared = {key for tag in tags for key in _dependencies().get(tag, [])}
    missing = sorted('%s (key %s)' % (module, MODULE_KEYS.get(module, module))
                     for module in _imports(directories)
                     if MODULE_KEYS.get(module, module) not in declared
                     and module not in OPTIONAL)
    assert not missing, '%s imports without a package.xml key: %s' % (kind, ', '.join(missing))


def test_optional_modules_are_an_extra_and_installed_for_the_tests():
    """dask.distributed has no rosdep key: a setup.py extra, and in requirements.txt for CI."""
    setup = (ROOT / 'setup.py').read_text()
    requirements = (ROOT / 'requirements.txt').read_text().split()
    for module, extra in OPTIONAL.items():
        assert "'%s': ['%s']" % (extra, module) in setup
        assert any(line.startswith(module + '==') for line in requirements), module
