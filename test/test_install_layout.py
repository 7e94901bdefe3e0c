"""``colcon build`` yields the install layout that ``ros2 run`` and ``ros2 launch`` rely on."""

from configparser import ConfigParser
import os
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'adaptive_rbf_control'
EXECUTABLES = ('controller', 'reference', 'recorder', 'scenario', 'replay', 'paper', 'sweep',
               'siso_sim', 'mems_sim', 'two_link_sim')


@pytest.fixture(scope='module')
def install(tmp_path_factory) -> Path:
    """Build the package with colcon into a fresh directory and return its install base."""
    base = tmp_path_factory.mktemp('colcon')
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        p for p in (sys.prefix, env.get('AMENT_PREFIX_PATH', '')) if p)
    result = subprocess.run(
        [sys.executable, '-m', 'colcon', 'build', '--base-paths', str(ROOT),
         '--build-base', str(base / 'build'), '--install-base', str(base / 'install'),
         '--event-handlers', 'console_cohesion-', 'summary-'],
        cwd=base, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return base / 'install' / PACKAGE


def site_packages(install: Path) -> Path:
    """Return the install's site-packages directory."""
    found = sorted(install.glob('lib/python3*/site-packages'))
    assert found, 'no site-packages under %s' % install
    return found[0]


@pytest.mark.parametrize('name', EXECUTABLES)
def test_executable_in_lib(install, name):
    """``ros2 run adaptive_rbf_control <name>`` looks in lib/<package>/."""
    exe = install / 'lib' / PACKAGE / name
    assert exe.is_file(), '%s missing' % exe
    assert os.access(exe, os.X_OK)


def test_share_layout(install):
    share = install / 'share'
    marker = share / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file()
    assert (share / PACKAGE / 'package.xml').is_file()
    installed = share / PACKAGE / 'config'
    configs = sorted(str(p.relative_to(installed)) for p in installed.rglob('*.yaml'))
    assert configs == sorted(str(p.relative_to(ROOT / 'config'))
                             for p in (ROOT / 'config').rglob('*.yaml'))
    assert 'ros2_control/two_link.yaml' in configs
    launches = sorted(p.name for p in (share / PACKAGE / 'launch').glob('*.launch.py'))
    assert launches == sorted(p.name for p in (ROOT / 'launch').glob('*.launch.py'))


def test_setup_cfg_puts_scripts_under_lib():
    cfg = ConfigParser()
    cfg.read(ROOT / 'setup.cfg')
    assert cfg['develop']['script_dir'] == '$base/lib/' + PACKAGE
    assert cfg['install']['install_scripts'] == '$base/lib/' + PACKAGE


@pytest.mark.parametrize('name', ('scenario', 'replay', 'paper', 'sweep'))
def test_installed_cli_runs(install, name):
    """The installed command-line tools run from the install tree alone."""
    env = dict(os.environ)
    env['PYTHONPATH'] = str(site_packages(install))
    env['AMENT_PREFIX_PATH'] = os.pathsep.join((str(install), sys.prefix))
    result = subprocess.run([sys.executable, str(install / 'lib' / PACKAGE / name), '--help'],
                            cwd=install, env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'usage' in result.stdout.lower()


def test_installed_package_share_is_found(install):
    """get_package_share_directory finds the installed configs (what launch files use)."""
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join((str(install), sys.prefix))
    code = ('from ament_index_python.packages import get_package_share_directory as g; '
            'print(g("%s"))' % PACKAGE)
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert Path(result.stdout.strip()) == install / 'share' / PACKAGE
