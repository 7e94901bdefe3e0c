"""The README's tables are what the code says: parameters, the paper's results, a wrong model."""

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


def agrees(shown: float, value: float) -> bool:
    """Return whether ``shown`` is ``value`` rounded to the README's two significant digits."""
    if shown == 0.0:
        return value == 0.0
    half_unit = 0.5 * 10.0 ** (math.floor(math.log10(abs(shown))) - 1)
    return abs(shown - value) <= 1.02 * half_unit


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
    result = run_offline(scenario)
    summary = summarise(result, scenario.scenario['rms_after_s'],
                        events=[time for time, _ in disturbance_events(scenario)],
                        band=scenario.scenario['settling_band'])
    assert row[1] == summary['law']
    for shown, value in zip(numbers(row[2]), summary['rms']):
        assert agrees(shown, value), (name, 'rms', shown, value)
    for shown, value in zip(numbers(row[3]), summary['rms_after']):
        assert agrees(shown, value), (name, 'rms_after', shown, value)


def mismatch_rows() -> dict:
    return {cells[0]: cells for cells in (
        [c.strip() for c in line.strip('|').split('|')]
        for line in section('mismatch').splitlines()[2:])}


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(mismatch_rows()))
def test_mismatch_table_is_what_the_runs_give(name):
    """Every RMS of the model-mismatch table is what the offline runs give, with and without."""
    from adaptive_rbf_control.paper import run_mismatch
    row = mismatch_rows()[name]
    [run] = run_mismatch([ROOT / 'config' / ('%s.yaml' % name)])
    assert row[1] == run['law']
    for shown, value in zip(numbers(row[2]), run['nominal']['rms_after']):
        assert agrees(shown, value), (name, 'nominal', shown, value)
    for shown, value in zip(numbers(row[3]), run['with_payload']['rms_after']):
        assert agrees(shown, value), (name, 'with_payload', shown, value)
