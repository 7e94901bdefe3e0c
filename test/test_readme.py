"""The README's tables are what the code says: parameters, the paper's results, a wrong model."""

import dataclasses
import math
from pathlib import Path
import re

from adaptive_rbf_control import parameters
from adaptive_rbf_control.config import load_scenario
from adaptive_rbf_control.offline import disturbance_events, run_offline, summarise
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()


def section(name: str) -> str:
    """Return the README text between ``<!-- name:begin -->`` and ``<!-- name:end -->``."""
    match = re.search(r'<!-- %s:begin -->\n(.*?)\n<!-- %s:end -->' % (name, name), README,
                      re.S)
    assert match, 'README has no %s section' % name
    return match.group(1)


def test_parameter_table_is_the_code():
    assert section('parameters') == parameters.markdown_table()


def results_rows() -> dict:
    rows = {}
    for line in section('results').splitlines()[2:]:
        cells = [c.strip() for c in line.strip('|').split('|')]
        rows[cells[0]] = cells
    return rows


def numbers(cell: str) -> list:
    return [None if v.strip() == '-' else float(v) for v in cell.split(',')] \
        if cell != '-' else []


def within(shown: float, values) -> bool:
    """Return whether ``shown`` is, to its two significant digits, within the ``values``."""
    if shown == 0.0:
        return all(value == 0.0 for value in values)
    half_unit = 0.5 * 10.0 ** (math.floor(math.log10(abs(shown))) - 1)
    return min(values) - 1.02 * half_unit <= shown <= max(values) + 1.02 * half_unit


#: Laws whose closed loop is chaotic: a change in the last digit of x(0) moves their figures,
#: so one run's digits are its machine's rounding (two_link_model_free's RMS e after 2 s of
#: joint 2 over the perturbed runs: 9.0e-05 to 1.1e-04; one run: 9.1e-05 on an AMD CPU,
#: 9.3e-05 on an Intel one). Their figures are checked to lie within what the runs give with
#: x(0)[0] moved by k 1e-15, k = 0 .. PERTURBATIONS - 1.
CHAOTIC_LAWS = ('model_free',)
PERTURBATIONS = 8


def perturbed(scenario, k: int):
    """Return ``scenario`` with its first initial state moved by k 1e-15 (explicit x(0) only)."""
    initial = list(scenario.simulator['initial_state'])
    assert len(initial) > 1, '%s: give initial_state to perturb it' % scenario.name
    initial[0] += k * 1e-15
    return dataclasses.replace(scenario, simulator=dict(scenario.simulator,
                                                        initial_state=initial))


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(results_rows()))
def test_results_table_is_what_the_runs_give(name):
    """
    Every RMS in the README's table is what the offline runner gives now, to its digits.

    ``make paper`` takes them from lockstep runs over DDS, which test_lockstep.py shows give
    the offline numbers.
    """
    row = results_rows()[name]
    scenario = load_scenario(ROOT / 'config' / ('%s.yaml' % name))
    runs = [perturbed(scenario, k) for k in range(PERTURBATIONS)] if (
        scenario.controller['law'] in CHAOTIC_LAWS) else [scenario]
    summaries = [summarise(run_offline(run), run.scenario['rms_after_s'],
                           events=[time for time, _ in disturbance_events(run)],
                           band=run.scenario['settling_band']) for run in runs]
    assert row[1] == summaries[0]['law']
    for column, key in ((2, 'rms'), (3, 'rms_after')):
        for j, shown in enumerate(numbers(row[column])):
            values = [summary[key][j] for summary in summaries]
            assert within(shown, values), (name, key, shown, values)


def mismatch_rows() -> dict:
    return {cells[0]: cells for cells in (
        [c.strip() for c in line.strip('|').split('|')]
        for line in section('mismatch').splitlines()[2:])}


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(mismatch_rows()))
def test_mismatch_table_is_what_the_runs_give(name, monkeypatch):
    """Every RMS of the model-mismatch table is what the offline runs give, with and without."""
    from adaptive_rbf_control import paper
    row = mismatch_rows()[name]
    path = ROOT / 'config' / ('%s.yaml' % name)
    runs = []
    for k in range(PERTURBATIONS if load_scenario(path).controller['law'] in CHAOTIC_LAWS
                   else 1):
        if k:
            monkeypatch.setattr(paper, 'load_scenario',
                                lambda source, k=k: perturbed(load_scenario(source), k))
        runs += paper.run_mismatch([path])
    assert row[1] == runs[0]['law']
    for column, key in ((2, 'nominal'), (3, 'with_payload')):
        for j, shown in enumerate(numbers(row[column])):
            values = [run[key]['rms_after'][j] for run in runs]
            assert within(shown, values), (name, key, shown, values)
