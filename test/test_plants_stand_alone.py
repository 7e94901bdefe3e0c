"""The plant package leans on the neutral modules only, never on the controller's side."""

from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: What both sides share: the codec, parameters and configuration, checks, node helpers, time.
NEUTRAL = {'adaptive_rbf_control', 'adaptive_rbf_control.cdr', 'adaptive_rbf_control.config',
           'adaptive_rbf_control.guards', 'adaptive_rbf_control.parameters',
           'adaptive_rbf_control.ros_common', 'adaptive_rbf_control.timebase'}


@pytest.mark.parametrize('module', ['plant_sims', 'plant_sims.simulation', 'plant_sims.sim_node',
                                    'plant_sims.integrator', 'plant_sims.disturbances'])
def test_plant_sims_imports_nothing_of_the_controller(module):
    """Each in a fresh interpreter: the laws, networks, factory, nodes, offline runner stay out."""
    code = ('import sys, %s; print(sorted(m for m in sys.modules '
            'if m.split(".")[0] == "adaptive_rbf_control"))' % module)
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            cwd=ROOT, timeout=60)
    assert result.returncode == 0, result.stderr
    imported = set(eval(result.stdout))  # a list of module names
    assert imported <= NEUTRAL, '%s imports %s' % (module, sorted(imported - NEUTRAL))
