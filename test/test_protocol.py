"""Every law and baseline behind one protocol, built by the registry from its own parameters."""

import dataclasses
import re

from adaptive_rbf_control import choices, factory, parameters
from adaptive_rbf_control.baselines import LQRGains, PIDGains
from adaptive_rbf_control.config import ConfigError, load_scenario, scenario_dir
from adaptive_rbf_control.laws import (Controller, Theorem1Gains, Theorem2Gains,
                                       Theorem3Gains)
from adaptive_rbf_control.offline import build_loop
import numpy as np
from plant_sims import make_plant
import pytest

#: A scenario of each law.
SCENARIOS = {'theorem1': 'example1_f_unknown', 'theorem2': 'example1_f_g_unknown',
             'theorem3': 'two_link', 'model_free': 'two_link_model_free', 'pid': 'example1_pid',
             'lqr': 'mems_lqr'}
#: The choices of the gains, by field: (gains class, field, the names it allows).
CHOICES = [(Theorem1Gains, 'robust_modification', choices.ROBUST_MODIFICATIONS),
           (Theorem2Gains, 'robust_modification', choices.ROBUST_MODIFICATIONS),
           (Theorem3Gains, 'robust_modification', choices.ROBUST_MODIFICATIONS),
           (Theorem2Gains, 'sliding_switch', choices.SLIDING_SWITCHES),
           (Theorem2Gains, 'projection', choices.PROJECTIONS),
           (PIDGains, 'anti_windup', choices.ANTI_WINDUP)]
#: Per law, gains that do not fit the controller: (fields, what the refusal says). Those that
#: change two fields have the second refused: the first must not have been installed either.
MISFITS = {
    'theorem1': ({'kv': 40.0, 'adaptation_gain': (1.0,) * 31},
                 'adaptation_gain has 31 entries but 30'),
    'theorem2': ({'adaptation_gain_f': 7.0, 'adaptation_gain_g': (1.0,) * 7},
                 'adaptation_gain_g has 7 entries but 30'),
    'theorem3': ({'kv': 60.0, 'adaptation_gain': (1.0,) * 29},
                 'adaptation_gain has 29 entries but 30'),
    'model_free': ({'kv': 60.0, 'adaptation_gain': (1.0,) * 149},
                   'adaptation_gain has 149 entries but 150'),
    'pid': ({'kp': (1.0, 2.0)}, 'kp has 2 entries but the controller has 1 axes'),
    'lqr': ({'effort_max': 0.5, 'gain': ((1.0, 2.0),)},
            'gain has shape (1, 2) but this controller has (1, 3)'),
}


def _loop(law: str):
    """Return (controller, plant, state, reference) of the law's scenario at t = 0."""
    scenario = load_scenario(scenario_dir() / ('%s.yaml' % SCENARIOS[law]))
    loop = build_loop(scenario)
    state = loop.controller_input(loop.simulator.state)
    return loop.controller, scenario, state, loop.reference.sample(0.0).copy()


def _steps(controller, state, reference, count: int = 3) -> list:
    """Step off the reference (so the weights and the integral move); return the results."""
    results = []
    for k in range(count):
        result = controller.step(0.001 * k, 0.001, state + 0.01 * (k + 1), reference)
        results.append((result.effort.copy(), result.internals))
    return results


def test_the_registry_holds_every_law_by_its_name():
    assert tuple(factory.REGISTRY) == choices.LAWS == parameters.LAWS
    assert all(name == law.name for name, law in factory.REGISTRY.items())


@pytest.mark.parametrize('law', choices.LAWS)
def test_every_law_implements_the_protocol(law):
    controller, scenario, state, reference = _loop(law)
    assert isinstance(controller, Controller)
    assert type(controller).__name__.lower().startswith(law.replace('_', ''))
    result = controller.step(0.0, 0.001, state, reference[:, :controller.order + 1])
    assert len(result.internals) == len(controller.internal_names)
    assert all(isinstance(name, str) for name in controller.internal_names)
    assert result.effort.shape == (controller.n_inputs,)
    assert reference.shape[0] == controller.n_outputs
    assert isinstance(controller.gains, controller.gains_type)


@pytest.mark.parametrize('law', choices.LAWS)
def test_the_registry_builds_each_law_from_its_own_parameters_only(law):
    # validate returns the law's parameters only: a builder reading another law's would fail.
    plants = {'theorem3': 'two_link', 'model_free': 'two_link', 'lqr': 'mems'}
    plant = plants.get(law, 'benchmark')
    values = parameters.validate(parameters.CONTROLLER, {'law': law, 'plant': plant})
    assert set(values) == set(factory.REGISTRY[law].parameters)
    controller = factory.make_controller(values, make_plant(plant))
    assert isinstance(controller, Controller)
    gains = factory.controller_gains(values, make_plant(plant))
    assert type(gains) is controller.gains_type


@pytest.mark.parametrize('law', choices.LAWS)
def test_set_gains_refuses_gains_that_do_not_fit_and_changes_nothing(law):
    controller, _, state, reference = _loop(law)
    twin, _, _, _ = _loop(law)
    before = controller.gains
    fields, words = MISFITS[law]
    with pytest.raises(ValueError, match=re.escape(words)):
        controller.set_gains(dataclasses.replace(before, **fields))
    other = next(g for g in (PIDGains(1.0, 1.0, 1.0), Theorem1Gains(1.0, [1.0], 1.0))
                 if not isinstance(g, controller.gains_type))
    with pytest.raises(ValueError, match='gains must be %s .got %s.' % (
            controller.gains_type.__name__, type(other).__name__)):
        controller.set_gains(other)
    assert controller.gains is before
    for (effort, internals), (effort_twin, internals_twin) in zip(
            _steps(controller, state, reference), _steps(twin, state, reference)):
        np.testing.assert_array_equal(effort, effort_twin)
        assert internals == internals_twin


@pytest.mark.parametrize('law', choices.LAWS)
def test_set_gains_swaps_valid_gains_in(law):
    controller, _, _, _ = _loop(law)
    gains = dataclasses.replace(controller.gains, effort_max=0.5)
    controller.set_gains(gains)
    assert controller.gains is gains


@pytest.mark.parametrize('gains, field, allowed', CHOICES)
def test_gains_refuse_a_choice_naming_what_is_allowed(gains, field, allowed):
    sample = {Theorem1Gains: lambda: Theorem1Gains(20.0, [15.0], 5.0),
              Theorem2Gains: lambda: Theorem2Gains(20.0, [15.0], 5.0, 1.0, 1.0,
                                                   boundary_layer=0.05),
              Theorem3Gains: lambda: Theorem3Gains(30.0, 20.0, 20.0),
              PIDGains: lambda: PIDGains(1.0, 1.0, 1.0)}[gains]()
    with pytest.raises(ValueError, match=', '.join("'%s'" % name for name in allowed)):
        dataclasses.replace(sample, **{field: 'bogus'})


@pytest.mark.parametrize('field, allowed', [
    ('robust_modification', choices.ROBUST_MODIFICATIONS),
    ('sliding_switch', choices.SLIDING_SWITCHES), ('projection', choices.PROJECTIONS),
    ('anti_windup', choices.ANTI_WINDUP), ('law', choices.LAWS),
    ('safe_effort', choices.SAFE_EFFORTS), ('reference_loss', choices.REFERENCE_LOSSES),
    ('trigger', choices.TRIGGERS)])
def test_the_parameter_table_takes_its_choices_from_the_one_definition(field, allowed):
    spec = next(s for s in parameters.CONTROLLER if s.name == field)
    assert spec.choices is allowed


@pytest.mark.parametrize('gains, words', [
    (lambda: Theorem1Gains(-1.0, [15.0], 5.0), 'kv must be a finite number > 0'),
    (lambda: Theorem2Gains(20.0, [15.0], 5.0, 1.0, 0.0), 'g_lower must be a finite number > 0'),
    (lambda: Theorem3Gains(30.0, [20.0, 20.0, 20.0], 20.0, sigma=-1.0),
     'sigma must be a finite number >= 0'),
    (lambda: PIDGains(1.0, 1.0, 1.0, effort_min=1.0, effort_max=0.0),
     'effort_min must be < effort_max'),
    (lambda: LQRGains([[1.0, np.nan]]), 'gain must be a finite'),
])
def test_gains_are_validated_on_construction(gains, words):
    with pytest.raises(ValueError, match=words):
        gains()


@pytest.mark.parametrize('law', choices.LAWS)
def test_a_law_table_holds_the_common_parameters_and_the_laws_own(law):
    table = parameters.law_table(law)
    names = {spec.name for spec in table}
    common = {spec.name for spec in parameters.CONTROLLER if spec.laws is None}
    assert common <= names
    for spec in parameters.CONTROLLER:
        assert spec.laws is None or set(spec.laws) <= set(choices.LAWS), spec
        assert (spec.name in names) == (spec.laws is None or law in spec.laws)


def test_theorem2_has_none_of_the_baselines_parameters():
    names = {spec.name for spec in parameters.law_table('theorem2')}
    assert not names & {'kp', 'ki', 'kd', 'anti_windup', 'lqr_q', 'lqr_r', 'lqr_set_point',
                        'lqr_discrete'}
    assert {'kv', 'lambda', 'F', 'G', 'g_l', 'sigma', 'projection'} <= names
    assert len(names) < len(parameters.CONTROLLER)


def test_a_scenario_giving_another_laws_key_is_refused_naming_both(tmp_path):
    text = (scenario_dir() / 'example1_f_g_unknown.yaml').read_text()
    path = tmp_path / 'mixed.yaml'
    path.write_text(text.replace('    kv: 20.0', '    kv: 20.0\n    kp: [1.0]\n    lqr_r: [1.0]'))
    with pytest.raises(ConfigError, match=r'\[controller\]: lqr_r: a parameter of law lqr; '
                                          r'kp: a parameter of law pid, not of law theorem2'):
        load_scenario(path)


def test_every_scenario_gives_its_own_laws_parameters_only():
    for path in sorted(scenario_dir().glob('*.yaml')):
        scenario = load_scenario(path)
        assert set(scenario.controller) == set(
            factory.REGISTRY[scenario.controller['law']].parameters), path


@pytest.mark.parametrize('table, key', [(parameters.CONTROLLER, 'state_timeout_s'),
                                        (parameters.SIMULATOR, 'effort_timeout_s')])
def test_a_watchdog_timeout_of_under_two_periods_is_refused_offline(table, key):
    with pytest.raises(ValueError, match=r'^f \[x\]: %s: must be at least 2 periods of '
                                         r'rate_hz = 500 Hz, 0.004 s \(got 0.003\)$' % key):
        parameters.validate(table, {key: 0.003, 'rate_hz': 500.0}, 'f [x]')
    assert parameters.validate(table, {key: 0.004, 'rate_hz': 500.0})[key] == 0.004


def test_a_scenario_breaking_a_cross_field_rule_is_refused(tmp_path):
    text = (scenario_dir() / 'example1_f_unknown.yaml').read_text()
    path = tmp_path / 'short.yaml'
    path.write_text(text.replace('    kv: 20.0', '    kv: 20.0\n    state_timeout_s: 0.001'))
    with pytest.raises(ConfigError, match='state_timeout_s: must be at least 2 periods'):
        load_scenario(path)


def test_a_law_not_in_the_choices_cannot_be_registered():
    with pytest.raises(ValueError, match='not in choices.LAWS'):
        factory.register(dataclasses.replace(factory.REGISTRY['pid'], name='mimo_free'))
