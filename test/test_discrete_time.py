"""
Where the continuous-time law of Theorem 2 breaks at a finite rate, and the fixes hold.

Example 1 (f and g unknown) run offline for a few seconds at the scenario's 1 kHz, with the
fixed forms (the defaults) and with the paper's forms selected.
"""

import dataclasses
from pathlib import Path

from adaptive_rbf_control import metrics
from adaptive_rbf_control.config import load_scenario
from adaptive_rbf_control.offline import run_offline
import pytest

ROOT = Path(__file__).resolve().parents[1]
DURATION_S = 3.0


def run(**overrides):
    base = load_scenario(ROOT / 'config' / 'example1_f_g_unknown.yaml')
    controller = dict(base.controller)
    controller.update(overrides)
    return run_offline(dataclasses.replace(base, controller=controller), DURATION_S)


def internal(result, name):
    return result.internals[:, result.internal_names.index(name)]


@pytest.mark.parametrize('normalised_g', [True, False])
def test_discrete_safe_projection_holds_g_hat_above_g_l(normalised_g):
    result = run(projection='discrete_safe', **{'rbf.normalised_g': normalised_g})
    assert internal(result, 'g_hat').min() >= 1.0
    assert metrics.rms(result.error[:, 0]) < 0.01


def test_paper_projection_lets_g_hat_fall_below_g_l():
    """(26) freezes P, not g_hat(x): along the trajectory g_hat(x) falls below g_l = 1."""
    paper = run(projection='paper', **{'rbf.normalised_g': False})
    safe = run(projection='discrete_safe', **{'rbf.normalised_g': False})
    assert (internal(paper, 'g_hat') < 1.0).sum() > 100
    assert metrics.rms(paper.error[:, 0]) > 5 * metrics.rms(safe.error[:, 0])


def test_normalised_g_network_keeps_the_projection_bounded():
    """The box projection of a normalised network keeps P bounded; min-norm steps inflate it."""
    boxed = run(projection='discrete_safe', **{'rbf.normalised_g': True})
    inflated = run(projection='discrete_safe', **{'rbf.normalised_g': False})
    assert internal(boxed, 'weight_norm_g').max() < 100.0
    bound = internal(boxed, 'weight_norm_g').max()
    assert internal(inflated, 'weight_norm_g').max() > 100 * bound


def test_boundary_layer_removes_the_chattering_of_sign():
    chattering = run(sliding_switch='sign')
    smooth = run(sliding_switch='saturation', boundary_layer=0.05)
    tv_sign = metrics.total_variation_rate(chattering.effort[:, 0], chattering.t)
    tv_smooth = metrics.total_variation_rate(smooth.effort[:, 0], smooth.t)
    assert tv_smooth < tv_sign / 20
    assert metrics.rms(smooth.error[:, 0]) < 3 * metrics.rms(chattering.error[:, 0])
