"""Shared fixtures: an environment of its own for every test that starts ROS 2 processes."""

import fcntl
import itertools
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile

import pytest
from waiting import complete_text

ROOT = Path(__file__).resolve().parents[1]

# Domains 1..99, whose RTPS ports (7650..32399) lie below the kernel's ephemeral ports, so an
# open port of a domain's range is a DDS participant's; each test takes one that no other
# process on this machine uses: none of its ports is open, no other test run holds its lock.
_FIRST_DOMAIN = 1
_DOMAIN_COUNT = 99
_domains = itertools.count((os.getpid() % 50))
_LOCKS = Path(tempfile.gettempdir()) / 'adaptive_rbf_control_domains'


def _rtps_ports_open(domain: int) -> bool:
    """Tell whether a UDP port of ``domain``'s RTPS range (7400 + 250 domain, 250) is open."""
    low = 7400 + 250 * domain
    for table in ('/proc/net/udp', '/proc/net/udp6'):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        if any(low <= int(row.split()[1].rsplit(':', 1)[1], 16) < low + 250 for row in rows):
            return True
    return False


def _free_domain():
    """Return (domain, its lock file, open and locked): a domain nothing else here uses."""
    _LOCKS.mkdir(exist_ok=True)
    for _ in range(2 * _DOMAIN_COUNT):
        domain = _FIRST_DOMAIN + next(_domains) % _DOMAIN_COUNT
        lock = open(_LOCKS / str(domain), 'w')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        if not _rtps_ports_open(domain):
            return domain, lock
        lock.close()
    raise RuntimeError('no free ROS domain in %d..%d' % (
        _FIRST_DOMAIN, _FIRST_DOMAIN + _DOMAIN_COUNT - 1))


def _prepend(path: str, current: str) -> str:
    parts = [p for p in current.split(os.pathsep) if p]
    return os.pathsep.join([path] + [p for p in parts if p != path])


_SHARED_KEYS = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION',
                'AMENT_PREFIX_PATH')


def _ros_environment(domain: int) -> dict:
    """Return the environment of ``ros_env`` in ``domain``."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    env['AMENT_PREFIX_PATH'] = _prepend(sys.prefix, env.get('AMENT_PREFIX_PATH', ''))
    env['PYTHONPATH'] = _prepend(str(ROOT), env.get('PYTHONPATH', ''))
    env['PYTHONUNBUFFERED'] = '1'
    return env


@pytest.fixture
def ros_env(monkeypatch):
    """
    Yield an environment for ROS 2 subprocesses, in a ROS_DOMAIN_ID nothing else here uses.

    DDS stays on loopback, Fast DDS is the RMW, the venv prefix is in AMENT_PREFIX_PATH and
    the repository root in PYTHONPATH. The same variables are set in this process for the
    test's duration, so an rclpy context made here joins the same domain. Other runs of the
    suite on the machine (other engineers, CI jobs) cannot meet it: the domain stays locked
    until the test ends.
    """
    domain, lock = _free_domain()
    with lock:
        env = _ros_environment(domain)
        for key in _SHARED_KEYS:
            monkeypatch.setenv(key, env[key])
        yield env


@pytest.fixture(scope='module')
def module_ros_env():
    """Yield an environment like ``ros_env``'s, one domain for all the tests of a module."""
    domain, lock = _free_domain()
    with lock, pytest.MonkeyPatch.context() as patch:
        env = _ros_environment(domain)
        for key in _SHARED_KEYS:
            patch.setenv(key, env[key])
        yield env


@pytest.fixture
def rclpy_context(ros_env):
    """Yield an initialised rclpy Context in the test's own domain; shut down afterwards."""
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


class NodeProcess:
    """A ROS 2 process started by a test, its stdout and stderr in files."""

    def __init__(self, name: str, args, env: dict, directory: Path, prefix=()) -> None:
        self.name = name
        self.stdout_path = directory / ('%s.out' % name)
        self.stderr_path = directory / ('%s.err' % name)
        with open(self.stdout_path, 'w') as out, open(self.stderr_path, 'w') as err:
            self.popen = subprocess.Popen([*prefix, sys.executable, *args], env=env, stdout=out,
                                          stderr=err, stdin=subprocess.DEVNULL, cwd=ROOT)

    def stdout(self) -> str:
        """Return what it printed so far: its complete lines while it runs."""
        return self._written(self.stdout_path)

    def stderr(self) -> str:
        """Return what it wrote to stderr so far: its complete lines while it runs."""
        return self._written(self.stderr_path)

    def _written(self, path: Path) -> str:
        # Checked before the read: a process that has exited has written all it will.
        return path.read_text() if self.popen.poll() is not None else complete_text(path)

    def stop(self, signum: int = signal.SIGINT, timeout: float = 20.0) -> int:
        """Send ``signum`` (if it still runs) and return its exit status (killed on timeout)."""
        if self.popen.poll() is None:
            self.popen.send_signal(signum)
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
            raise AssertionError('%s did not exit within %.0f s of signal %d' % (
                self.name, timeout, signum))

    def wait(self, timeout: float = 60.0) -> int:
        """Wait for it to exit by itself and return its status."""
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
            raise AssertionError('%s did not exit within %.0f s' % (self.name, timeout))


@pytest.fixture
def node_processes(ros_env, tmp_path):
    """
    Yield ``start(name, *args, prefix=())``: run ``*prefix python *args`` in the test's domain.

    Processes still running at the end of the test get SIGINT, then SIGKILL after 10 s.
    """
    started = []

    def start(name: str, *args: str, prefix=()) -> NodeProcess:
        process = NodeProcess(name, args, ros_env, tmp_path, prefix)
        started.append(process)
        return process

    yield start
    for process in started:
        if process.popen.poll() is None:
            process.popen.send_signal(signal.SIGINT)
    for process in started:
        try:
            process.popen.wait(10.0)
        except subprocess.TimeoutExpired:
            process.popen.kill()
            process.popen.wait()
