"""
The ``sweep`` command, its batched loops against the single offline run, and its outputs.

Its points, the table, ``best.yaml`` and the figures, the executors (local processes, a Dask
cluster), and ``best.yaml`` loaded into a running controller as ``ros2 param load`` does it.
"""

import csv
import math
from pathlib import Path

from adaptive_rbf_control.batch.loop import BATCH_LAWS, run_batch, run_single
from adaptive_rbf_control.config import load_scenario, scenario_files
from adaptive_rbf_control.sweep import cli, execute, points, table
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
EXAMPLE1 = CONFIG / 'example1_f_unknown.yaml'
#: The relative tolerance of a batched loop's figures against the single run's (the issue's).
SAME = 1e-9
#: A gain of every law a handful of points vary, with its values.
MAIN_GAIN = {'theorem1': ('kv', (10.0, 20.0, 40.0)), 'theorem2': ('kv', (10.0, 20.0, 40.0)),
             'theorem3': ('kv', (15.0, 30.0, 60.0)), 'model_free': ('kv', (15.0, 30.0, 60.0)),
             'pid': ('kd', None), 'lqr': ('lqr_r', None)}


def _scenario(name: str):
    return load_scenario(CONFIG / name)


# --- the points --------------------------------------------------------------------------

@pytest.mark.parametrize('text, label, values', [
    ('kv=5:50:10', 'kv', tuple(float(v) for v in np.linspace(5.0, 50.0, 10))),
    ('kv=1:100:3', 'kv', (1.0, 50.5, 100.0)),
    ('lambda=5,10,20', 'lambda', (5.0, 10.0, 20.0)),
    ('lambda[0]=5,10', 'lambda[0]', (5.0, 10.0)),
    ('width=[0.5,1];[1,2]', 'rbf.width', ((0.5, 1.0), (1.0, 2.0))),
    ('rbf.neurons=10:30:3', 'rbf.neurons', (10, 20, 30)),
])
def test_an_axis_is_a_range_a_list_an_element_or_whole_vectors(text, label, values):
    axis = points.parse_axis(text, 'theorem1')
    assert axis.label == label
    assert axis.values == pytest.approx(values) if not isinstance(values[0], tuple) \
        else axis.values == values


@pytest.mark.parametrize('text, reason', [
    ('kv', 'write NAME=VALUES'),
    ('speed=1,2', 'not a parameter a sweep of law theorem1 can set'),
    ('law=1,2', 'not a parameter'),
    ('kv[0]=1,2', 'kv is a scalar'),
    ('kv=a,b', 'is not a number'),
    ('rbf.neurons=10.5', 'takes integers'),
    ('kv=1:2:0', 'count'),
])
def test_a_bad_axis_says_what_is_allowed(text, reason):
    with pytest.raises(ValueError, match=reason):
        points.parse_axis(text, 'theorem1')


def test_a_grid_is_every_combination_and_a_draw_is_reproducible():
    axes = [points.parse_axis('kv=5:50:4', 'theorem1'), points.parse_axis('F=0.01,1,100',
                                                                          'theorem1')]
    assert len(points.grid(axes)) == 12
    assert points.grid(axes)[1] == {'kv': 5.0, 'F': 1.0}
    assert not axes[0].logarithmic and axes[1].logarithmic
    drawn = points.draw(axes, 2000, seed=3)
    assert drawn == points.draw(axes, 2000, seed=3) != points.draw(axes, 2000, seed=4)
    kv = np.array([p['kv'] for p in drawn])
    adaptation = np.array([p['F'] for p in drawn])
    assert kv.min() >= 5.0 and kv.max() <= 50.0 and abs(np.median(kv) - 27.5) < 2.0
    assert adaptation.min() >= 0.01 and adaptation.max() <= 100.0
    assert abs(np.median(np.log10(adaptation))) < 0.2, 'F spans decades: log-uniform'


def test_a_point_sets_the_controller_and_rate_hz_the_whole_loop():
    scenario = _scenario('two_link.yaml')
    changed = points.scenario_of(scenario, {'lambda': 5.0, 'rbf.width[1]': 2.0,
                                            'rate_hz': 500.0})
    assert changed.controller['lambda'] == [5.0, 5.0]
    assert changed.controller['rbf.width'][:2] == [scenario.controller['rbf.width'][0], 2.0]
    assert changed.reference['rate_hz'] == changed.simulator['rate_hz'] == 500.0
    assert scenario.controller['lambda'] == [20.0, 20.0], 'the base scenario is unchanged'
    with pytest.raises(ValueError, match='kv must be a finite number > 0'):
        points.scenario_of(scenario, {'kv': -1.0})


# --- the batched loops against the single runs ---------------------------------------------

def _points_of(scenario) -> list:
    law = scenario.controller['law']
    name, values = MAIN_GAIN[law]
    base = scenario.controller[name]
    if values is None:
        scalar = base[0] if isinstance(base, list) else base
        values = (0.5 * scalar, scalar, 2.0 * scalar)
    return [{name: value} for value in values]


def _close(a, b) -> bool:
    if a is None or b is None:
        return a is b
    return len(a) == len(b) and all(
        x is y if x is None or y is None else x == y or math.isclose(x, y, rel_tol=SAME)
        for x, y in zip(a, b))


@pytest.mark.parametrize('path', scenario_files(), ids=lambda p: p.stem)
def test_every_point_of_a_batch_is_the_single_offline_run(path):
    """Every law: a handful of points batched give the single runs' figures to 1e-9."""
    scenario = load_scenario(path)
    chosen = [points.scenario_of(scenario, point) for point in _points_of(scenario)]
    duration = max(0.5, min(scenario.scenario['duration_s'],
                            scenario.scenario['rms_after_s'] + 0.5))
    batched = run_batch(chosen, duration)
    law = scenario.controller['law']
    for outcome, single in zip(batched, (run_single(s, duration) for s in chosen)):
        assert outcome.batched == (law in BATCH_LAWS), 'batched only where the law can'
        assert outcome.failed == single.failed, (outcome.why, single.why)
        for name, values in single.figures.items():
            assert _close(outcome.figures[name], values), (name, outcome.figures[name], values)


def test_a_loop_that_diverges_is_a_result_and_the_others_go_on():
    """Without effort limits, kv dt = 100 diverges, batched and alone; the others go on."""
    scenario = _scenario('example1_f_unknown.yaml')
    scenario = points.scenario_of(scenario, {'effort_min': -1e300, 'effort_max': 1e300})
    chosen = [points.scenario_of(scenario, {'kv': value}) for value in (20.0, 1e5, 30.0)]
    outcomes = run_batch(chosen, 1.0)
    assert [o.failed for o in outcomes] == [False, True, False], [o.why for o in outcomes]
    assert outcomes[1].why and outcomes[1].figures == {}
    single = run_single(chosen[1], 1.0)
    assert single.failed and single.why
    assert _close(outcomes[2].figures['rms'], run_single(chosen[2], 1.0).figures['rms'])


def test_refused_values_are_a_failed_point_not_a_crash():
    outcomes = execute.run_chunk(_scenario('example1_f_unknown.yaml'),
                                 [{'kv': 20.0}, {'kv': -5.0}], 0.2)
    assert not outcomes[0].failed
    assert outcomes[1].failed and 'kv must be a finite number > 0' in outcomes[1].why


# --- the table, best.yaml, figures ----------------------------------------------------------

def _rows(figures_list, failed=()):
    from adaptive_rbf_control.batch.loop import Outcome
    outcomes = [Outcome(failed=True, why='x') if i in failed else Outcome(figures=f)
                for i, f in enumerate(figures_list)]
    names = table.Names(('y',), ('u',), ())
    return table.make_rows([{'kv': float(i)} for i in range(len(outcomes))], outcomes, names)


def _figures(objective, effort):
    return {'rms': [objective], 'rms_after': [objective], 'peak_error': [objective],
            'peak_effort': [effort], 'rms_effort': [effort], 'tv_effort': [effort],
            'settling_s': []}


def test_the_best_point_fits_the_effort_and_the_front_is_unbeaten():
    rows = _rows([_figures(0.1, 10.0), _figures(0.01, 100.0), _figures(0.05, 20.0),
                  _figures(0.2, 50.0), _figures(0.001, 1.0)], failed=(4,))
    assert table.best_row(rows)['point'] == 1
    assert table.best_row(rows, max_effort=30.0)['point'] == 2
    assert table.best_row(rows, max_effort=5.0) is None
    assert sorted(table.pareto(rows)) == [0, 1, 2], 'point 3 is beaten by 2; 4 failed'


def test_the_command_writes_the_table_best_yaml_and_figures(tmp_path, capsys):
    out = tmp_path / 'sweep'
    status = cli.main([str(EXAMPLE1), '--set', 'kv=10:40:3', '--set', 'lambda=5,15',
                       '--duration', '2.5', '--workers', '1', '--out', str(out),
                       '--max-effort', '100'])
    assert status == 0, capsys.readouterr().err
    with (out / 'sweep.csv').open() as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 6 and {'kv', 'lambda', 'rms', 'rms_after', 'peak_effort', 'rms_effort',
                               'tv_effort', 'objective', 'failed', 'why'} <= set(rows[0])
    best = min(rows, key=lambda row: float(row['objective']))
    written = load_scenario(out / 'best.yaml')
    assert written.controller['kv'] == float(best['kv'])
    assert written.controller['lambda'] == [float(best['lambda'])]
    assert written.simulator == load_scenario(EXAMPLE1).simulator
    assert (out / 'objective.png').stat().st_size > 0 and (out / 'pareto.png').stat().st_size
    said = capsys.readouterr().out
    assert 'best: kv=%s, lambda=%s' % (best['kv'], best['lambda']) in said
    assert 'ros2 param load /controller' in said


@pytest.mark.parametrize('arguments, reason', [
    (['--set', 'kq=1,2'], 'kq is not a parameter'),
    ([], 'give at least one --set'),
    (['--set', 'kv=1,2', '--executor', 'ftp://x'], 'local or dask://HOST:PORT'),
    (['--set', 'kv=1,2', '--duration', '1'], 'needs runs longer than rms_after_s = 2 s'),
    (['--set', 'kv=1,2', '--objective', 'settling_s'], 'has none'),
])
def test_a_bad_argument_is_one_line_and_status_2(capsys, arguments, reason):
    assert cli.main([str(EXAMPLE1), '--workers', '1', *arguments]) == 2
    error = capsys.readouterr().err
    assert reason in error and error.count('\n') == 1, error


def test_an_unreachable_dask_scheduler_is_one_line(capsys, monkeypatch):
    pytest.importorskip('distributed', reason='the dask extra is not installed')
    monkeypatch.setattr(execute, 'CONNECT_S', 1)
    assert cli.main([str(EXAMPLE1), '--set', 'kv=1,2', '--duration', '2.5',
                     '--executor', 'dask://127.0.0.1:9']) == 2
    error = capsys.readouterr().err
    assert 'no Dask scheduler answers at tcp://127.0.0.1:9' in error, error


@pytest.mark.parametrize('path', sorted(CONFIG.glob('**/*.yaml')), ids=lambda p: p.stem)
def test_the_command_works_on_every_scenario_file(path, tmp_path):
    scenario = load_scenario(path)
    name, _ = MAIN_GAIN[scenario.controller['law']]
    base = scenario.controller[name]
    scalar = base[0] if isinstance(base, list) else base
    status = cli.main([str(path), '--set', '%s=%r,%r' % (name, scalar, 1.5 * scalar),
                       '--duration', '0.3', '--objective', 'rms', '--workers', '1',
                       '--out', str(tmp_path)])
    assert status == 0
    swept = [points.scenario_of(scenario, {name: value}).controller[name]
             for value in (scalar, 1.5 * scalar)]
    assert load_scenario(tmp_path / 'best.yaml').controller[name] in swept
    with (tmp_path / 'sweep.csv').open() as stream:
        assert len(list(csv.DictReader(stream))) == 2


# --- executors -----------------------------------------------------------------------------

def test_chunks_cover_the_points_one_per_worker_at_least():
    assert execute.chunks(256, 2) == [(0, 128), (128, 256)]
    assert execute.chunks(600, 2, 256) == [(0, 200), (200, 400), (400, 600)]
    assert execute.chunks(1, 4) == [(0, 1)]
    assert execute.chunks(0, 2) == []


def _sweep_points():
    axes = [points.parse_axis('kv=10:40:3', 'theorem1'), points.parse_axis('F=0.5,2',
                                                                           'theorem1')]
    return points.grid(axes)


def _same_outcomes(a, b) -> None:
    assert [o.failed for o in a] == [o.failed for o in b]
    assert [o.figures for o in a] == [o.figures for o in b]


def test_local_processes_give_the_in_process_outcomes():
    scenario = _scenario('example1_f_unknown.yaml')
    alone = execute.run_points(scenario, _sweep_points(), 0.5)
    with execute.executor_of('local', 2) as pool:
        _same_outcomes(execute.run_points(scenario, _sweep_points(), 0.5, executor=pool),
                       alone)


def test_a_dask_cluster_gives_the_same_table():
    distributed = pytest.importorskip('distributed', reason='the dask extra is not installed')
    scenario = _scenario('example1_f_unknown.yaml')
    alone = execute.run_points(scenario, _sweep_points(), 0.5)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith('tcp://')
        with execute.executor_of('dask://' + address[len('tcp://'):]) as pool:
            _same_outcomes(execute.run_points(scenario, _sweep_points(), 0.5, executor=pool),
                           alone)


# --- best.yaml on a running controller -------------------------------------------------------

@pytest.mark.ros
def test_best_yaml_loads_into_a_running_controller(node_processes, rclpy_context, tmp_path):
    """
    What ``ros2 param load /controller best.yaml`` does, as ros2param does it.

    It reads every section of the file into one request (rclpy's
    ``parameter_dict_from_yaml_file`` without target nodes): the gains are set, the read-only
    entries keep their values, the other nodes' parameters are refused as not the
    controller's; nothing else changes.
    """
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python
    from waiting import spin_until
    scenario = _scenario('example1_f_unknown.yaml')
    best = table.write_best(scenario, {'kv': 33.0, 'lambda': 12.0}, tmp_path / 'best.yaml',
                            'a test')
    node_processes('controller', '-m', 'adaptive_rbf_control.nodes.controller', '--ros-args',
                   '--params-file', str(EXAMPLE1))
    loaded = parameter_dict_from_yaml_file(str(best), False)
    node = Node('loader', context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    try:
        def call(kind, name, request):
            client = node.create_client(kind, '/controller/' + name)
            spin_until(executor, client.service_is_ready, 'the controller', 45.0)
            future = client.call_async(request)
            spin_until(executor, future.done, 'its answer', 10.0)
            return future.result()

        answer = call(SetParameters, 'set_parameters', SetParameters.Request(
            parameters=list(loaded.values())))
        results = dict(zip(loaded, answer.results))
        assert results['kv'].successful and results['lambda'].successful
        controller = set(scenario.controller)
        for name, result in results.items():
            if not result.successful:
                assert name not in controller or 'read-only' in result.reason, (
                    name, result.reason)
        names = ['kv', 'lambda', 'F', 'law', 'rbf.neurons', 'rate_hz']
        values = call(GetParameters, 'get_parameters', GetParameters.Request(names=names))
        got = dict(zip(names, (parameter_value_to_python(v) for v in values.values)))
        assert got['kv'] == 33.0 and list(got['lambda']) == [12.0]
        assert got['F'] == scenario.controller['F'] and got['law'] == 'theorem1'
        assert got['rbf.neurons'] == 30 and got['rate_hz'] == 1000.0
    finally:
        node.destroy_node()
        executor.shutdown()
