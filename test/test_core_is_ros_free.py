"""The control core and the plant models import numpy and scipy only, never rclpy."""

import ast
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE = ('adaptive_rbf_control.rbf', 'adaptive_rbf_control.filtered_error',
        'adaptive_rbf_control.laws', 'adaptive_rbf_control.baselines',
        'adaptive_rbf_control.references', 'adaptive_rbf_control.metrics',
        'adaptive_rbf_control.parameters', 'adaptive_rbf_control.config',
        'adaptive_rbf_control.factory', 'adaptive_rbf_control.offline',
        'adaptive_rbf_control.guards', 'adaptive_rbf_control.recording.writer',
        'adaptive_rbf_control.recording.reader', 'adaptive_rbf_control.figures',
        'adaptive_rbf_control.paper', 'adaptive_rbf_control.replay.cli',
        'adaptive_rbf_control.cdr', 'adaptive_rbf_control.choices', 'adaptive_rbf_control.loop',
        'adaptive_rbf_control.realtime', 'adaptive_rbf_control.batch.loop',
        'adaptive_rbf_control.batch.siso', 'adaptive_rbf_control.batch.mimo',
        'adaptive_rbf_control.sweep.cli', 'plant_sims.batch',
        'plant_sims', 'plant_sims.build', 'plant_sims.simulation', 'plant_sims.integrator',
        'plant_sims.disturbances', 'plant_sims.benchmark', 'plant_sims.mems',
        'plant_sims.two_link')


@pytest.mark.parametrize('module', CORE)
def test_importing_does_not_import_rclpy(module):
    """Each in a fresh interpreter, so no other test's imports count."""
    code = 'import sys, %s; print(sorted(m for m in sys.modules if m.startswith("rclpy")))' % (
        module)
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            cwd=ROOT, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == '[]', '%s imports %s' % (module, result.stdout)


#: What the plant package may use of adaptive_rbf_control: the neutral modules.
NEUTRAL = {'adaptive_rbf_control', 'adaptive_rbf_control.parameters',
           'adaptive_rbf_control.config', 'adaptive_rbf_control.timebase',
           'adaptive_rbf_control.cdr', 'adaptive_rbf_control.guards',
           'adaptive_rbf_control.ros_common', 'adaptive_rbf_control.choices',
           'adaptive_rbf_control.realtime'}


@pytest.mark.parametrize('module', ['plant_sims', 'plant_sims.build', 'plant_sims.simulation',
                                    'plant_sims.sim_node', 'plant_sims.batch'])
def test_the_plants_import_nothing_of_the_controller_side(module):
    """plant_sims uses only the neutral modules: no laws, network, factory or nodes."""
    code = ('import sys, %s; print(sorted(m for m in sys.modules '
            'if m.startswith("adaptive_rbf_control")))' % module)
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            cwd=ROOT, timeout=60)
    assert result.returncode == 0, result.stderr
    imported = set(ast.literal_eval(result.stdout))
    assert imported <= NEUTRAL, '%s imports %s' % (module, sorted(imported - NEUTRAL))
