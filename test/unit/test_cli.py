"""The ``cellmap`` command line tool, end to end."""

import io
import json
import os
import subprocess
import sys

from cellmap_planner import cli
from cellmap_planner.io.demo_world import load_demo_world, smooth_terrain
from cellmap_planner.io.maps import GridMap, load_movingai, save_map
import numpy as np
from PIL import Image
import pytest
from reference import walk_route

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def parse_table(stdout):
    """Return the rows of the printed front table as lists of strings."""
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.split()[:3] == ['#', 'length', '[m]'])
    header = lines[start].split()
    rows = []
    for line in lines[start + 1:]:
        if not line.strip():
            break
        rows.append(line.split())
    return header, rows


def check_result(doc, header, rows, free, costs, names):
    """Check front.json against the printed table and re-walk every route."""
    front = doc['front']
    assert len(front) == len(rows) == len(doc['counts']) == len(doc['routes']) > 0
    assert header == ['#', 'length', '[m]'] + sum((n.split() for n in names), []) + ['paths']
    assert doc['objectives'] == ['length'] + names
    goals = [tuple(c) for c in doc['goals']['cells']]
    starts = [tuple(c) for c in doc['start']['cells']]
    resolution = doc['map']['resolution']
    for i, (vector, count, route, row) in enumerate(zip(front, doc['counts'], doc['routes'],
                                                        rows)):
        cells = np.array(route['cells'])
        assert walk_route(free, costs, goals, cells, start=starts) == tuple(vector)
        assert row[0] == str(i + 1)
        assert row[1] == f'{vector[0] * resolution / doc["straight"]:.3f}'
        assert row[2:-1] == [str(v) for v in vector[1:]]
        assert row[-1] == str(count)
        ox, oy, _ = doc['map']['origin']
        np.testing.assert_allclose(route['xy'], np.column_stack(
            [ox + (cells[:, 1] + 0.5) * resolution, oy + (cells[:, 0] + 0.5) * resolution]))
    assert doc['total_paths'] == sum(doc['counts'])


def check_png(path):
    with Image.open(path) as img:
        assert img.format == 'PNG'
        assert img.size[0] > 100 and img.size[1] > 100
        img.load()


def test_plan_with_no_arguments_runs_on_the_demo_world(tmp_path):
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([REPO] + [p for p in [env.get('PYTHONPATH')] if p])
    proc = subprocess.run([sys.executable, '-m', 'cellmap_planner.cli', 'plan'],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    assert 'Pareto front:' in proc.stdout
    header, rows = parse_table(proc.stdout)
    out = tmp_path / 'cellmap_out'
    doc = json.loads((out / 'front.json').read_text())
    world = load_demo_world()
    assert doc['goals']['cells'] == [list(world.goal_cell)]
    assert doc['start']['cells'] == [list(world.start_cell)]
    np.testing.assert_allclose(doc['goals']['xy'], [world.goal_xy])
    assert doc['map']['height'] == doc['map']['width'] == 117
    check_result(doc, header, rows, world.free, world.cost, ['cost'])
    check_png(out / 'routes.png')
    check_png(out / 'front.png')


def test_installed_command_finds_the_demo_world_without_ament_env(tmp_path):
    # A plain `pip install .` and a bare `cellmap plan`: no AMENT_PREFIX_PATH, no source tree.
    script = os.path.join(os.path.dirname(sys.executable), 'cellmap')
    if not os.path.isfile(script):
        pytest.skip(f'cellmap is not installed next to {sys.executable} (run ./run_tests.sh)')
    env = {k: v for k, v in os.environ.items()
           if k not in ('AMENT_PREFIX_PATH', 'PYTHONPATH', 'COLCON_PREFIX_PATH')}
    proc = subprocess.run([script, 'plan', '--no-plots', '--out', str(tmp_path / 'o')],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    assert 'Pareto front:' in proc.stdout


def run(argv, capsys):
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_cells_and_metres_give_the_same_answer(tmp_path, capsys):
    world = load_demo_world()
    g, s = world.goal_cell, world.start_cell
    code, out_cells, _ = run(['plan', '--cells', '--goal', f'{g[0]},{g[1]}', '--start',
                              f'{s[0]},{s[1]}', '--out', str(tmp_path / 'a'), '--no-plots'],
                             capsys)
    assert code == 0
    # A point anywhere inside the cell selects the cell.
    x, y = world.goal_xy
    sx, sy = world.start_xy
    code, out_xy, _ = run(['plan', '--goal', f'{x + 0.04},{y - 0.04}', '--start',
                           f'{sx - 0.04},{sy}', '--out', str(tmp_path / 'b'), '--no-plots'],
                          capsys)
    assert code == 0
    a = json.loads((tmp_path / 'a' / 'front.json').read_text())
    b = json.loads((tmp_path / 'b' / 'front.json').read_text())
    assert a['front'] == b['front'] and a['counts'] == b['counts']
    assert parse_table(out_cells) == parse_table(out_xy)
    assert not (tmp_path / 'a' / 'routes.png').exists()


def small_map(tmp_path, occupancy, resolution=0.5):
    grid = GridMap(np.asarray(occupancy, dtype=np.int8), resolution, (0.0, 0.0, 0.0))
    save_map(tmp_path / 'small.yaml', grid)
    return tmp_path / 'small.yaml', grid


def test_several_cost_layers_and_iterative_method(tmp_path, capsys):
    rng = np.random.default_rng(4)
    occupancy = np.where(rng.random((9, 11)) < 0.15, 100, 0)
    occupancy[0, 0] = occupancy[8, 10] = 0
    path, grid = small_map(tmp_path, occupancy)
    layers = [rng.integers(0, 10, size=(9, 11)) for _ in range(2)]
    for k, layer in enumerate(layers):
        np.save(tmp_path / f'c{k}.npy', layer)
    free = grid.free()
    costs = np.stack([np.where(free, layer, 0) for layer in layers])
    docs = {}
    for method in ('label_setting', 'iterative'):
        out = tmp_path / method
        code, stdout, err = run(['plan', '--map', str(path), '--cost', str(tmp_path / 'c0.npy'),
                                 '--cost', str(tmp_path / 'c1.npy'), '--cells', '--goal',
                                 '8,10', '--start', '0,0', '--method', method, '--out',
                                 str(out)], capsys)
        assert code == 0, err
        header, rows = parse_table(stdout)
        docs[method] = json.loads((out / 'front.json').read_text())
        check_result(docs[method], header, rows, free, costs, ['cost 1', 'cost 2'])
        check_png(out / 'front.png')
        check_png(out / 'routes.png')
    assert docs['label_setting']['front'] == docs['iterative']['front']
    assert docs['label_setting']['counts'] == docs['iterative']['counts']
    assert len(docs['iterative']['front'][0]) == 3


def test_movingai_map_with_synthetic_terrain(tmp_path, capsys):
    path = os.path.join(REPO, 'config', 'maps', 'maze-32-32-2.map')
    grid = load_movingai(path)
    free = grid.free()
    cells = np.argwhere(free)
    goal, start = cells[0], cells[-1]
    code, stdout, err = run(['plan', '--map', path, '--cells', '--goal', f'{goal[0]},{goal[1]}',
                             '--start', f'{start[0]},{start[1]}', '--seed', '5', '--out',
                             str(tmp_path), '--no-plots'], capsys)
    assert code == 0, err
    assert "synthetic terrain 'smooth' (seed 5)" in err
    doc = json.loads((tmp_path / 'front.json').read_text())
    cost = np.where(free, smooth_terrain(grid.shape, seed=5), 0)
    check_result(doc, *parse_table(stdout), free, cost, ['cost'])
    assert doc['map']['resolution'] == 1.0
    # --terrain flat: one objective is always 0, so the front is the shortest length only.
    code, stdout, err = run(['plan', '--map', path, '--cells', '--goal', f'{goal[0]},{goal[1]}',
                             '--start', f'{start[0]},{start[1]}', '--terrain', 'flat',
                             '--resolution', '0.25', '--out', str(tmp_path), '--no-plots'],
                            capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / 'front.json').read_text())
    assert len(doc['front']) == 1 and doc['front'][0][1] == 0
    assert doc['map']['resolution'] == 0.25


def test_unreachable_start_exits_1(tmp_path, capsys):
    occupancy = np.zeros((5, 5))
    occupancy[:, 2] = 100
    path, _ = small_map(tmp_path, occupancy)
    code, stdout, err = run(['plan', '--map', str(path), '--terrain', 'flat', '--cells',
                             '--goal', '0,4', '--start', '0,0', '--out', str(tmp_path),
                             '--no-plots'], capsys)
    assert code == 1
    assert 'no path' in stdout
    doc = json.loads((tmp_path / 'front.json').read_text())
    assert doc['front'] == [] and doc['routes'] == []


def one_line_error(code, err, *fragments):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert 'Traceback' not in err
    for fragment in fragments:
        assert fragment in lines[0]


def test_input_errors_exit_2_with_one_line(tmp_path, capsys):
    out = ['--out', str(tmp_path), '--no-plots']
    world = load_demo_world()
    code, _, err = run(['plan', '--map', str(tmp_path / 'missing.yaml'), '--goal', '1,1',
                        '--start', '2,2'] + out, capsys)
    one_line_error(code, err, 'missing.yaml', 'not found')

    bad = tmp_path / 'bad.yaml'
    bad.write_text('image: x.pgm\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n'
                   'free_thresh: 0.25\n')
    code, _, err = run(['plan', '--map', str(bad), '--goal', '1,1', '--start', '2,2'] + out,
                       capsys)
    one_line_error(code, err, 'bad.yaml', "'resolution'")

    code, _, err = run(['plan', '--goal', '50,50'] + out, capsys)
    one_line_error(code, err, '--goal', 'outside')
    code, _, err = run(['plan', '--cells', '--start', '-1,3'] + out, capsys)
    one_line_error(code, err, '--start', 'outside')

    row, col = np.argwhere(~world.free)[0]
    x, y = world.grid.cell_to_world(row, col)
    code, _, err = run(['plan', '--start', f'{x},{y}'] + out, capsys)
    one_line_error(code, err, '--start', 'obstacle')
    code, _, err = run(['plan', '--cells', '--goal', f'{row},{col}'] + out, capsys)
    one_line_error(code, err, '--goal', 'obstacle')

    for text in ('abc', '1,2,3', '1;', 'nan,1'):
        code, _, err = run(['plan', '--start', text] + out, capsys)
        if text == '1;':
            one_line_error(code, err, '--start', "'1'")
        else:
            one_line_error(code, err, '--start')
    code, _, err = run(['plan', '--cells', '--start', '1.5,2'] + out, capsys)
    one_line_error(code, err, 'ROW,COL')

    path, _ = small_map(tmp_path, np.zeros((4, 4)))
    code, _, err = run(['plan', '--map', str(path), '--start', '0.2,0.2'] + out, capsys)
    one_line_error(code, err, '--goal', 'required')
    code, _, err = run(['plan', '--map', str(path), '--resolution', '2', '--goal', '0.2,0.2',
                        '--start', '1,1'] + out, capsys)
    one_line_error(code, err, '--resolution')

    np.save(tmp_path / 'wrong.npy', np.zeros((3, 3), dtype=np.int64))
    code, _, err = run(['plan', '--cost', str(tmp_path / 'wrong.npy')] + out, capsys)
    one_line_error(code, err, 'wrong.npy', "'shape'")


@pytest.mark.parametrize('argv', [[], ['plan', '--bogus'], ['plan', '--method', 'magic'],
                                  ['plan', '--cost', 'a.npy', '--terrain', 'flat']])
def test_usage_errors_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    assert info.value.code == 2
    assert 'usage: cellmap' in capsys.readouterr().err


def test_progress_is_shown_only_for_slow_builds():
    stream = io.StringIO()
    progress = cli._Progress(stream, delay=60.0)
    progress(1000)
    progress.done()
    assert stream.getvalue() == ''
    progress = cli._Progress(stream, delay=0.0)
    progress(1234567)
    progress(2345678)  # Not a terminal: at most one line per 5 s.
    progress.done()
    assert stream.getvalue() == 'building database: 1,234,567 labels, 0.0 s\n'


def test_negative_coordinates_and_a_goal_area(tmp_path, capsys):
    grid = GridMap(np.zeros((6, 8), dtype=np.int8), 0.5, (-2.0, -1.5, 0.0))
    save_map(tmp_path / 'neg.yaml', grid)
    # Cells (0, 0) and (5, 7); a goal area of two cells, one given per --goal and one after ';'.
    code, stdout, err = run(['plan', '--map', str(tmp_path / 'neg.yaml'), '--terrain', 'flat',
                             '--start', '-1.9,-1.4', '--goal', '1.9,1.4;1.4,1.4',
                             '--out', str(tmp_path), '--no-plots'], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / 'front.json').read_text())
    assert doc['start']['cells'] == [[0, 0]]
    assert doc['goals']['cells'] == [[5, 7], [5, 6]]
    np.testing.assert_allclose(doc['start']['xy'], [[-1.75, -1.25]])
    check_result(doc, *parse_table(stdout), grid.free(), np.zeros((6, 8), dtype=np.int64),
                 ['cost'])
    # The nearer goal cell (5, 6) ends the only optimal route: 5 diagonal + 1 straight moves.
    assert doc['front'] == [[5 * 14 + 10, 0]]


def test_plan_with_alternatives_prints_saves_and_draws_them(tmp_path, capsys):
    from cellmap_planner import build_database
    from cellmap_planner.alternatives import route_share
    code, stdout, _ = run(['plan', '--out', str(tmp_path), '--alternatives', '4',
                           '--max-share', '0.6', '--corridor', '2'], capsys)
    assert code == 0
    doc = json.loads((tmp_path / 'front.json').read_text())
    alt = doc['alternatives']
    assert (alt['max_routes'], alt['max_share'], alt['corridor_cells']) == (4, 0.6, 2)
    rows = alt['rows']
    assert 2 <= len(rows) <= 4 and rows[0] == 0 and rows == sorted(rows)
    # The library's answer for the same world, and the rule on the saved routes.
    world = load_demo_world()
    db = build_database(world.free, world.cost, [tuple(world.goal_cell)])
    assert db.alternatives(tuple(world.start_cell), 4, 0.6, 2).rows.tolist() == rows
    routes = [np.array(doc['routes'][r]['cells']) for r in rows]
    for i in range(len(rows)):
        for j in range(i + 1, len(rows)):
            assert route_share(routes[i], routes[j], 2) <= 0.6
            assert alt['shares'][i][j] == pytest.approx(route_share(routes[i], routes[j], 2))
    lines = stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith('alternatives'))
    assert f'{len(rows)} of {len(doc["front"])} routes' in lines[head]
    assert lines[head].endswith(', '.join(f'#{r + 1}' for r in rows))
    for k, r in enumerate(rows):
        assert lines[head + 1 + k].strip().startswith(f'{k + 1}: route #{r + 1},')
    check_png(tmp_path / 'routes.png')
    check_png(tmp_path / 'front.png')
    code, _, err = run(['plan', '--out', str(tmp_path), '--no-plots', '--alternatives', '2',
                        '--max-share', '2'], capsys)
    one_line_error(code, err, 'max_share')
