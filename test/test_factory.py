"""Building a loop's objects from parameter dicts: the checks that span several parameters."""

from adaptive_rbf_control import factory, parameters, timebase
from adaptive_rbf_control.config import load_scenario, scenario_dir
from adaptive_rbf_control.offline import run_offline
import numpy as np
from plant_sims import make_plant
import pytest


def controller_params(**values):
    return parameters.validate(parameters.CONTROLLER, values)


@pytest.mark.parametrize('plant, law, lambdas, words', [
    ('mems', 'theorem1', [15.0], 'lambda must have 2 values'),
    ('benchmark', 'theorem2', [15.0, 10.0], 'lambda must have 1 value'),
    ('two_link', 'theorem1', [15.0], 'use theorem3, model_free, pid or lqr'),
    ('benchmark', 'theorem3', [15.0], 'use theorem1, theorem2, pid or lqr'),
])
def test_gains_that_do_not_fit_the_plant_are_refused(plant, law, lambdas, words):
    params = controller_params(law=law, plant=plant, **{'lambda': lambdas})
    with pytest.raises(ValueError, match=words):
        factory.controller_gains(params, make_plant(plant))


def test_operating_point_of_the_mems_is_the_papers():
    x_eq, u_eq = factory.operating_point(make_plant('mems'), [0.5])
    np.testing.assert_allclose(x_eq, [10.0, 0.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(u_eq, [0.05], atol=1e-12)


def test_tick_dt_uses_integer_nanoseconds():
    period = timebase.period_ns(1000.0)
    assert period == 1_000_000
    assert timebase.tick_dt(5 * period, None, period) == 0.001
    assert timebase.tick_dt(5 * period, 3 * period, period) == 0.002
    assert timebase.seconds(123 * period) == 0.123


@pytest.mark.parametrize('section', ['simulator', 'reference'])
def test_offline_run_needs_one_rate_for_the_whole_loop(section):
    # The lockstep loop has one period: the simulator steps by it and the reference publishes
    # the sample one period ahead.
    scenario = load_scenario(scenario_dir() / 'example1_f_unknown.yaml')
    getattr(scenario, section)['rate_hz'] = 500.0
    name = scenario.simulator_name if section == 'simulator' else 'reference'
    with pytest.raises(ValueError, match='controller rate_hz .1000. and %s rate_hz .500. must '
                                         'be equal' % name):
        run_offline(scenario, duration_s=0.01)
