"""Tests of the output disturbances and of their configuration parsing."""

import math

import numpy as np
from plant_sims import make_plant, parse_disturbances, Simulator
from plant_sims.base import PlantModel
from plant_sims.disturbances import SineDisturbance, StepDisturbance
import pytest

PERIOD_NS = 1_000_000  # 1 ms


class StillPlant(PlantModel):
    """A plant that never moves: state changes are the disturbances' alone."""

    name = 'still'
    relative_degree = 1

    def __init__(self, n_outputs=1):
        self.state_names = tuple(f'y{i + 1}' for i in range(n_outputs)) + ('other',)
        self.state_units = ('1',) * (n_outputs + 1)
        self.input_names = ('u',)
        self.input_units = ('1',)
        self.output_names = self.state_names[:-1]
        self.joint_names = self.state_names
        # Outputs are stored after the unrelated state, to check the index is honoured.
        self.output_index = tuple(range(1, n_outputs + 1))

    @property
    def default_initial_state(self):
        return np.zeros(self.n_states)

    def rates(self, state, effort):
        return (0.0,) * len(state)

    def drift(self, x):
        return 0.0

    def input_gain(self, x):
        return 1.0


def _run(disturbances, n_outputs=1, ticks=100, initial=None):
    """Return the states at t_0 .. t_ticks of a StillPlant; row k is the state at k ms."""
    plant = StillPlant(n_outputs)
    sim = Simulator(plant, initial, PERIOD_NS, 1, disturbances)
    states = [sim.state]
    for _ in range(ticks):
        sim.advance([0.0])
        states.append(sim.state)
    return np.array(states)


@pytest.mark.parametrize('time_s, first_tick', [(0.02, 20), (0.0205, 21), (0.0, 0),
                                                (0.0999, 100)])
def test_step_applies_once(time_s, first_tick):
    states = _run([StepDisturbance(time_s, 0.2)])
    outputs = states[:, 1]
    np.testing.assert_array_equal(outputs[:first_tick], 0.0)
    np.testing.assert_array_equal(outputs[first_tick:], 0.2)
    np.testing.assert_array_equal(states[:, 0], 0.0)


def test_step_after_the_run_never_applies():
    np.testing.assert_array_equal(_run([StepDisturbance(1.0, 0.2)]), 0.0)


@pytest.mark.parametrize('magnitude, expected', [(0.1, [0.1, 0.1]), ((0.1, 0.0), [0.1, 0.0]),
                                                 ([0.0, -0.3], [0.0, -0.3])])
def test_magnitude_per_output(magnitude, expected):
    states = _run([StepDisturbance(0.05, magnitude)], n_outputs=2)
    np.testing.assert_array_equal(states[-1], [0.0] + expected)
    np.testing.assert_array_equal(states[49], 0.0)


def test_magnitude_length_must_match_outputs():
    with pytest.raises(ValueError, match='magnitude has 3 entries but the plant has 2 outputs'):
        _run([StepDisturbance(0.05, (0.1, 0.2, 0.3))], n_outputs=2)


@pytest.mark.parametrize('start_s, duration_s, frequency_hz', [
    (0.02, 0.03, 100.0 / 3.0),   # one whole period: ends at zero
    (0.01, 0.05, 7.0),           # ends displaced
    (0.0105, 0.0301, 25.0),      # window edges between ticks
])
def test_sine_follows_d_in_window_and_nothing_outside(start_s, duration_s, frequency_hz):
    magnitude = 0.1
    states = _run([SineDisturbance(start_s, duration_s, magnitude, frequency_hz)],
                  initial=[0.0, 0.5])
    t = np.arange(states.shape[0]) * 1e-3
    end_s = start_s + duration_s
    inside = (t > start_s) & (t <= end_s)
    expected = 0.5 + magnitude * np.sin(2 * math.pi * frequency_hz * (t[inside] - start_s))
    np.testing.assert_allclose(states[inside, 1], expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(states[t <= start_s, 1], 0.5)
    after = states[t > end_s, 1]
    final = 0.5 + magnitude * math.sin(2 * math.pi * frequency_hz * duration_s)
    np.testing.assert_allclose(after, final, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(after, after[0])
    np.testing.assert_array_equal(states[:, 0], 0.0)


def test_sine_over_whole_periods_leaves_no_displacement():
    states = _run([SineDisturbance(0.02, 0.03, 0.1, 100.0 / 3.0)], initial=[0.0, 0.5])
    assert states[-1, 1] == pytest.approx(0.5, abs=1e-15)


def test_disturbances_add_up():
    both = _run([StepDisturbance(0.03, 0.2), SineDisturbance(0.01, 0.05, 0.1, 20.0)])
    step = _run([StepDisturbance(0.03, 0.2)])
    sine = _run([SineDisturbance(0.01, 0.05, 0.1, 20.0)])
    np.testing.assert_allclose(both, step + sine, atol=1e-15)


def test_mems_step_displaces_the_gap_only():
    """Fig. 5's disturbance: at rest at gap 0.5, the gap jumps by 0.2 at the step's tick."""
    plant = make_plant('mems')
    eq = plant.equilibrium(0.5)
    sim = Simulator(plant, eq.state, PERIOD_NS, 4, [StepDisturbance(0.005, 0.2)])
    for _ in range(5):
        sim.advance([eq.voltage])
    np.testing.assert_allclose(sim.state, [10.0, 0.7, 0.0], atol=1e-12)


def test_arm_sine_disturbs_the_chosen_joint():
    plant = make_plant('two_link')
    base = Simulator(plant, None, PERIOD_NS, 1)
    disturbed = Simulator(plant, None, PERIOD_NS, 1, [SineDisturbance(0.0, 0.01, (0.0, 0.05),
                                                                      25.0)])
    base.advance([0.0, 0.0])
    disturbed.advance([0.0, 0.0])
    delta = disturbed.state - base.state
    np.testing.assert_allclose(delta, [0.0, 0.05 * math.sin(2 * math.pi * 25.0 * 1e-3), 0, 0],
                               atol=1e-15)


# Configuration parsing.

def test_parse_builds_the_configured_disturbances():
    parsed = parse_disturbances([
        {'kind': 'step', 'time_s': 20.0, 'magnitude': 0.2},
        {'kind': 'sine', 'start_s': 20, 'duration_s': 0.3, 'magnitude': [0.1, 0.0],
         'frequency_hz': 5.0},
    ])
    assert parsed == (StepDisturbance(20.0, 0.2), SineDisturbance(20.0, 0.3, (0.1, 0.0), 5.0))
    assert parse_disturbances([]) == ()


@pytest.mark.parametrize('specs, message', [
    ([{'kind': 'ramp'}], r"disturbances\[0\]: unknown kind 'ramp'; allowed kinds: 'sine', "
                         r"'step'"),
    ([{'time_s': 1.0}], r"disturbances\[0\] has no 'kind'; allowed kinds: 'sine', 'step'"),
    ([{'kind': 'step', 'time_s': 1.0, 'magnitude': 0.2, 'time': 2.0}],
     r"disturbances\[0\] \(kind 'step'\): unknown key 'time'; allowed keys: 'kind', "
     r"'time_s', 'magnitude'"),
    ([{'kind': 'step', 'time_s': 1.0, 'magnitude': 0.2},
      {'kind': 'sine', 'start_s': 1.0, 'duration_s': 0.3, 'magnitude': 0.1, 'freq': 5.0}],
     r"disturbances\[1\] \(kind 'sine'\): unknown key 'freq'; allowed keys: 'kind', "
     r"'start_s', 'duration_s', 'magnitude', 'frequency_hz'"),
    ([{'kind': 'sine', 'start_s': 1.0, 'duration_s': 0.3, 'magnitude': 0.1}],
     r"disturbances\[0\] \(kind 'sine'\): missing key\(s\) 'frequency_hz'; required keys"),
    ([{'kind': 'sine', 'start_s': 1.0, 'duration_s': -0.3, 'magnitude': 0.1,
       'frequency_hz': 5.0}],
     r'disturbances\[0\]: sine disturbance: duration_s must be a finite number > 0 '
     r'\(got -0.3\)'),
    ([{'kind': 'step', 'time_s': -1.0, 'magnitude': 0.2}],
     r'disturbances\[0\]: step disturbance: time_s must be >= 0 \(got -1.0\)'),
    ([{'kind': 'step', 'time_s': 1.0, 'magnitude': 'big'}],
     r'disturbances\[0\]: step disturbance: magnitude \(a number, or a list with one per '
     r"output\) must be a finite number \(got 'big'\)"),
    ([{'kind': 'step', 'time_s': 1.0, 'magnitude': [0.1, math.nan]}],
     r'magnitude\[1\] must be a finite number \(got nan\)'),
    ([{'kind': 'step', 'time_s': 1.0, 'magnitude': []}], r'non-empty list'),
    ([{'kind': 'sine', 'start_s': 0.0, 'duration_s': 0.3, 'magnitude': 0.1,
       'frequency_hz': 0.0}], r'frequency_hz must be a finite number > 0'),
    ([['step', 1.0, 0.2]], r"disturbances\[0\] must be a mapping with a kind \('sine', "
                           r"'step'\)"),
    ({'kind': 'step', 'time_s': 1.0, 'magnitude': 0.2}, 'disturbances must be a list of '
                                                        'mappings'),
    ('step', 'disturbances must be a list of mappings'),
])
def test_parse_errors_name_the_problem_and_what_is_allowed(specs, message):
    with pytest.raises(ValueError, match=message):
        parse_disturbances(specs)


def test_simulator_rejects_non_disturbances():
    with pytest.raises(ValueError, match='use parse_disturbances for config'):
        Simulator(StillPlant(), None, PERIOD_NS, 1, [{'kind': 'step'}])
