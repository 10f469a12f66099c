"""
The package's layers: imports only point down, and no module imports itself in a circle.

Read from the sources (every ``import`` statement, also those inside
functions), so a late import that closes a circle counts as much as a
top-level one.  The layers, lowest first:

0. base: ``errors``, ``conventions``, ``grid_values``, ``answer``, ``geometry``,
   ``grid``, ``graph``, ``pareto``, ``memory``
1. ``engine/``: the build and query kernels
2. the database and what serves it: ``database``, ``store/`` (the file format
   and the cache), ``namoa``, ``selection``
3. ``io/``: map files, the demo world, pictures
4. ``service/``: the ROS-free planning service
5. ``ros/`` and ``cli``: the ROS adapter and the demo, the command line tool
6. the package's ``__init__``

The drivers outside the package (``tools/``, shared by the tests and the
benchmarks, and ``bench/``) import nothing from ``test/``.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = 'cellmap_planner'

LAYERS = {
    'errors': 0, 'conventions': 0, 'grid_values': 0, 'answer': 0, 'geometry': 0, 'grid': 0,
    'graph': 0, 'pareto': 0, 'memory': 0,
    'engine': 1,
    'database': 2, 'store': 2, 'namoa': 2, 'selection': 2, 'alternatives': 2,
    'io': 3,
    'service': 4,
    'ros': 5, 'cli': 5,
}
# The package itself: nothing inside may import it.
TOP = {''}


def module_files():
    """Return ``{dotted name below the package: path}`` of every module of the package."""
    files = {}
    for path in sorted((ROOT / PACKAGE).rglob('*.py')):
        parts = list(path.relative_to(ROOT / PACKAGE).with_suffix('').parts)
        if parts[-1] == '__init__':
            parts = parts[:-1]
        files['.'.join(parts)] = path
    return files


def imports_of(name, path, modules):
    """Return the package modules that module ``name`` imports (as dotted names)."""
    is_package = path.name == '__init__.py'
    here = name.split('.') if name else []
    package = here if is_package else here[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
            found.update(t.split('.', 1)[1] if '.' in t else ''
                         for t in targets if t.split('.')[0] == PACKAGE)
            continue
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level == 0:
            if not node.module or node.module.split('.')[0] != PACKAGE:
                continue
            base = node.module.split('.')[1:]
        else:
            base = package[:len(package) - (node.level - 1)] + (
                node.module.split('.') if node.module else [])
        dotted = '.'.join(base)
        # `from pkg import mod` imports the sub-module where one exists by that name.
        subs = [f'{dotted}.{a.name}' if dotted else a.name for a in node.names]
        hits = [s for s in subs if s in modules]
        found.update(hits if hits else [dotted])
    found.discard(name)
    return found


def layer(name):
    if name in TOP:
        return 6
    return LAYERS[name.split('.')[0]]


def graph():
    modules = module_files()
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def test_every_module_has_a_layer():
    unknown = sorted(n for n in module_files() if n not in TOP and n.split('.')[0] not in LAYERS)
    assert not unknown, f'modules outside the layer table (add them to LAYERS): {unknown}'


def test_imports_only_point_down():
    upward = sorted(f'{src} (layer {layer(src)}) imports {dst} (layer {layer(dst)})'
                    for src, dsts in graph().items() for dst in dsts
                    if layer(dst) > layer(src) or (dst in TOP and src not in TOP))
    assert not upward, 'imports that point up:\n' + '\n'.join(upward)


def find_cycle(edges):
    """Return one import circle of ``edges`` as a list of names, or None."""
    state = {}
    stack = []

    def visit(n):
        state[n] = 'open'
        stack.append(n)
        for m in sorted(edges.get(n, ())):
            if state.get(m) == 'open':
                return stack[stack.index(m):] + [m]
            if m not in state:
                cycle = visit(m)
                if cycle:
                    return cycle
        stack.pop()
        state[n] = 'done'
        return None

    for n in sorted(edges):
        if n not in state:
            cycle = visit(n)
            if cycle:
                return cycle
    return None


def test_no_import_cycle():
    edges = graph()
    # A sub-module's import of its own package (`from . import x` resolves to x) is no
    # circle, but a package __init__ that imports a module which imports the package is.
    cycle = find_cycle(edges)
    assert cycle is None, 'import circle: ' + ' -> '.join(n or PACKAGE for n in cycle)


@pytest.mark.parametrize('edges, expected', [
    ({'a': {'b'}, 'b': {'c'}, 'c': set()}, None),
    ({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}, ['a', 'b', 'c', 'a']),
    ({'a': {'a'}}, ['a', 'a']),
])
def test_find_cycle_finds_circles(edges, expected):
    assert find_cycle(edges) == expected


def test_imports_are_read_from_late_imports_too(tmp_path):
    pkg = tmp_path / PACKAGE
    (pkg / 'engine').mkdir(parents=True)
    source = ('from ..grid import x\n'
              'def f():\n'
              '    from ..database import build\n'
              '    from . import kernels\n')
    (pkg / 'engine' / 'mod.py').write_text(source)
    modules = {'grid': None, 'database': None, 'engine.kernels': None, 'engine.mod': None}
    found = imports_of('engine.mod', pkg / 'engine' / 'mod.py', modules)
    assert found == {'grid', 'database', 'engine.kernels'}


def outside_imports(path):
    """Return the top-level names ``path`` imports and the strings it puts on ``sys.path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names, paths = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split('.')[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr in ('insert', 'append')
              and ast.unparse(node.func.value) == 'sys.path'):
            paths.append(ast.unparse(node))
    return names, paths


# The one sys.path change allowed outside test/: bench_node.py puts the checkout's tools/
# (the graph harness shared with the ROS tests) on its path, as bench/common.py names it.
ALLOWED_PATH_CHANGES = {'sys.path.insert(0, TOOLS)'}


def test_the_benchmarks_and_tools_import_nothing_from_the_tests():
    import common       # bench/common.py (bench/ is on the tests' path, see pytest.ini)

    assert Path(common.TOOLS) == ROOT / 'tools'
    test_modules = {p.stem for p in (ROOT / 'test').rglob('*.py')}
    drivers = sorted((ROOT / 'bench').rglob('*.py')) + sorted((ROOT / 'tools').rglob('*.py'))
    assert {p.name for p in drivers} >= {'bench_node.py', 'bench_suite.py', 'runner.py',
                                         'harness.py', 'run.py'}
    for path in drivers:
        names, paths = outside_imports(path)
        where = path.relative_to(ROOT)
        assert not names & test_modules, f'{where} imports {sorted(names & test_modules)}'
        assert set(paths) <= ALLOWED_PATH_CHANGES, f'{where} changes sys.path: {paths}'


def test_outside_imports_sees_test_helpers_and_path_changes(tmp_path):
    source = ('import sys\n'
              'sys.path.insert(0, "test/support")\n'
              'from reference import walk_route\n'
              'import harness\n')
    (tmp_path / 'b.py').write_text(source)
    names, paths = outside_imports(tmp_path / 'b.py')
    assert names == {'sys', 'reference', 'harness'}
    assert paths == ["sys.path.insert(0, 'test/support')"]
