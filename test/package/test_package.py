"""
The package is a correct ament_python package.

package.xml is format 3 and declares what the code imports, the console
scripts of setup.py point at existing ``main`` functions, a ``pip install``
put the data files where the ament index finds them, and ``colcon build``
produces the layout ``ros2 run`` expects.
"""

import ast
import filecmp
import importlib.metadata
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest
from ros_available import MISSING

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = 'cellmap_planner'

# Python import name -> rosdep key, for the third-party Python packages the code may use.
PYTHON_KEYS = {
    'numpy': 'python3-numpy',
    'yaml': 'python3-yaml',
    'PIL': 'python3-pil',
    'matplotlib': 'python3-matplotlib',
    'numba': 'python3-numba',
    'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis',
}
# The modules that need ROS; the reverse check (every declared dependency is used) waits
# for them.
ROS_SIDE_MODULES = ('ros/node', 'ros/convert', 'ros/demo_client')
# Build and lint tools whose rosdep key is implied by the build type or the test runner.
TOOL_IMPORTS = {'setuptools', 'ament_flake8', 'ament_pep257'}


def package_xml():
    return ET.parse(ROOT / 'package.xml').getroot()


def depends(kind):
    return {e.text.strip() for e in package_xml().findall(kind)}


def imported_modules(paths):
    """Return the top-level names of every absolute import in ``paths`` (any nesting)."""
    names = set()
    for path in paths:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names


def third_party(names, local=()):
    return {n for n in names
            if n not in sys.stdlib_module_names and n != PACKAGE and n not in local}


def rosdep_key(name):
    # ROS Python packages (rclpy, *_msgs, launch, launch_ros) are their own keys.
    return PYTHON_KEYS.get(name, name)


def setup_py_call():
    tree = ast.parse((ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            return node
    raise AssertionError('setup.py has no setup(...) call')


def setup_keyword(name):
    for keyword in setup_py_call().keywords:
        if keyword.arg == name:
            return ast.literal_eval(keyword.value)
    raise AssertionError(f'setup.py: setup() has no {name}= argument')


def console_scripts():
    """Return ``{script: (module, function)}`` from setup.py."""
    scripts = {}
    for spec in setup_keyword('entry_points')['console_scripts']:
        name, target = (s.strip() for s in spec.split('='))
        module, function = target.split(':')
        scripts[name] = (module, function)
    return scripts


def copy_sources(dest):
    """Copy the package sources to ``dest``, without the venv, VCS data and build outputs."""
    skip = ('.git', '.venv', 'build', 'install', 'log', 'out', '.pytest_cache', '.hypothesis',
            '__pycache__', '*.egg-info')
    shutil.copytree(ROOT, dest, ignore=shutil.ignore_patterns(*skip))


def source_files(top):
    top = ROOT / top
    return sorted(p.relative_to(ROOT) for p in top.rglob('*')
                  if p.is_file() and '__pycache__' not in p.parts
                  and not p.name.startswith('.') and p.suffix != '.pyc')


# --- package.xml -----------------------------------------------------------------------------

@pytest.mark.linter
def test_package_xml_is_format_3():
    root = package_xml()
    assert root.tag == 'package'
    assert root.get('format') == '3'
    assert root.findtext('name') == PACKAGE
    assert root.findtext('version') == setup_keyword('version') == '0.1.0'
    assert root.findtext('license') == 'Apache-2.0'
    assert root.find('maintainer').get('email')
    assert root.find('export').findtext('build_type') == 'ament_python'


@pytest.mark.linter
def test_package_xml_passes_catkin_pkg_validation():
    # catkin_pkg is the parser rosdep, bloom and colcon use; it comes with
    # colcon-common-extensions (requirements.txt).
    package = pytest.importorskip('catkin_pkg.package')
    parsed = package.parse_package(str(ROOT / 'package.xml'))
    parsed.validate()
    assert parsed.name == PACKAGE
    assert parsed.package_format == 3
    assert parsed.get_build_type() == 'ament_python'


@pytest.mark.linter
def test_package_xml_declares_every_import_of_the_code():
    code = sorted((ROOT / PACKAGE).rglob('*.py')) + sorted((ROOT / 'launch').glob('*.py'))
    imports = third_party(imported_modules(code)) - TOOL_IMPORTS
    declared = depends('exec_depend') | depends('depend')
    missing = sorted(f'{name} (key {rosdep_key(name)})' for name in imports
                     if rosdep_key(name) not in declared)
    assert not missing, f'imported by the package but not an exec_depend: {missing}'


def driver_files():
    """Return the test and benchmark drivers outside the package: ``tools/`` and ``bench/``."""
    return sorted((ROOT / 'tools').rglob('*.py')) + sorted((ROOT / 'bench').rglob('*.py'))


@pytest.mark.linter
def test_package_xml_declares_every_import_of_the_tests():
    # The tests, and the drivers they import from the checkout (tools/, bench/).
    tests = sorted((ROOT / 'test').rglob('*.py')) + driver_files()
    local = {p.stem for p in tests} | {p.parent.name for p in tests if p.name == '__init__.py'}
    imports = third_party(imported_modules(tests), local) - TOOL_IMPORTS
    declared = depends('test_depend') | depends('exec_depend') | depends('depend')
    missing = sorted(f'{name} (key {rosdep_key(name)})' for name in imports
                     if rosdep_key(name) not in declared)
    assert not missing, f'imported by the tests but not a test_depend: {missing}'


@pytest.mark.linter
def test_package_xml_declares_nothing_unused():
    absent = [f'{PACKAGE}/{m}.py' for m in ROS_SIDE_MODULES
              if not (ROOT / PACKAGE / f'{m}.py').exists()]
    if not list((ROOT / 'launch').glob('*.launch.py')):
        absent.append('launch/*.launch.py')
    if absent:
        pytest.skip(f'waits for {", ".join(absent)} (the modules that use the ROS '
                    'dependencies); the other package.xml checks still apply')
    code = sorted((ROOT / PACKAGE).rglob('*.py')) + sorted((ROOT / 'launch').glob('*.py'))
    used = {rosdep_key(n) for n in third_party(imported_modules(code))}
    unused = sorted(depends('exec_depend') - used)
    assert not unused, f'exec_depends no module imports: {unused}'


# --- setup.py --------------------------------------------------------------------------------

@pytest.mark.parametrize('script', sorted(console_scripts()))
def test_console_script_points_at_a_main_function(script):
    module, function = console_scripts()[script]
    assert module.startswith(PACKAGE + '.')
    path = ROOT.joinpath(*module.split('.')).with_suffix('.py')
    if not path.exists():
        pytest.skip(f'{script}: {module} is not written yet ({path.relative_to(ROOT)})')
    tree = ast.parse(path.read_text())
    functions = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert function in functions, f'{path.relative_to(ROOT)} has no top-level {function}()'
    args = functions[function].args
    required = len(args.posonlyargs) + len(args.args) - len(args.defaults)
    assert required == 0, f'{module}:{function}() must be callable without arguments'


def test_setup_py_installs_the_ament_files():
    data = dict(_evaluated_data_files())
    assert data['share/ament_index/resource_index/packages'] == ['resource/cellmap_planner']
    assert (ROOT / 'resource' / PACKAGE).is_file()
    assert 'package.xml' in data[f'share/{PACKAGE}']
    installed = {str(Path(target, Path(src).name)) for target, sources in data.items()
                 for src in sources}
    for path in source_files('config'):
        assert str(Path('share', PACKAGE, path)) in installed, f'{path} is not installed'
    for path in sorted((ROOT / 'launch').glob('*.launch.py')):
        assert f'share/{PACKAGE}/launch/{path.name}' in installed


def _evaluated_data_files():
    """Run setup.py's data_files expression (it globs) with setup() stubbed out."""
    captured = {}
    code = compile((ROOT / 'setup.py').read_text(), 'setup.py', 'exec')
    import setuptools
    real_setup = setuptools.setup
    cwd = os.getcwd()
    try:
        setuptools.setup = lambda **kw: captured.update(kw)
        os.chdir(ROOT)
        exec(code, {'__name__': '__main__', '__file__': str(ROOT / 'setup.py')})
    finally:
        setuptools.setup = real_setup
        os.chdir(cwd)
    return captured['data_files']


# --- the installed package (pip install . into this interpreter's prefix) ---------------------

def installed_distribution():
    try:
        dist = importlib.metadata.distribution(PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        pytest.skip(f'{PACKAGE} is not installed in {sys.prefix}; ./run_tests.sh installs it')
    return dist


def test_installed_console_scripts_match_setup_py():
    dist = installed_distribution()
    installed = {ep.name: ep.value for ep in dist.entry_points if ep.group == 'console_scripts'}
    expected = {name: f'{m}:{f}' for name, (m, f) in console_scripts().items()}
    assert installed == expected
    bindir = Path(sys.executable).parent
    for name in expected:
        assert (bindir / name).is_file(), f'no {name} script in {bindir}'


def test_installed_share_directory_is_found_by_the_ament_index():
    installed_distribution()
    prefix = Path(sys.prefix)
    if str(prefix) not in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        pytest.skip(f'AMENT_PREFIX_PATH does not list {prefix}; ./run_tests.sh sets it')
    from ament_index_python.packages import get_package_share_directory
    share = Path(get_package_share_directory(PACKAGE))
    assert share == prefix / 'share' / PACKAGE
    assert filecmp.cmp(share / 'package.xml', ROOT / 'package.xml', shallow=False)
    for path in source_files('config'):
        target = share / path
        assert target.is_file(), f'{path} is not installed in {share}'
        assert filecmp.cmp(target, ROOT / path, shallow=False), f'{target} is stale'
    for path in sorted((ROOT / 'launch').glob('*.launch.py')):
        assert (share / 'launch' / path.name).is_file()


# --- what ships: the product only, no side effects at import --------------------------------

#: What a graph harness or a test runner defines (tools/harness.py, tools/run.py): no installed
#: module may define any of these.
DRIVER_NAMES = {'GraphClient', 'PlannerProcess', 'check_answer', 'run_fuzz', 'run_storm',
                'run_bounded', 'worker_args', 'shm_cleanup'}
#: File names of drivers and tests, never installed.
DRIVER_FILES = ('harness.py', 'run.py', 'conftest.py', 'test_*.py')


def installed_modules(dist):
    """
    Return ``{dotted name: path}`` of every module the installed distribution holds.

    Its ``.py`` files in site-packages (the pip RECORD); data files such as
    ``share/cellmap_planner/launch/*.launch.py`` lie outside (``../``) and are
    no modules.
    """
    modules = {}
    for f in dist.files or ():
        if f.suffix != '.py' or f.parts[0] == '..':
            continue
        parts = list(f.with_suffix('').parts)
        if parts[-1] == '__init__':
            parts = parts[:-1]
        modules['.'.join(parts)] = Path(f.locate())
    return modules


def defined_names(path):
    """Return the names of the top-level functions and classes of ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    return {n.name for n in tree.body
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))}


def test_the_installed_package_is_the_product_only():
    """The installed file list holds the library, the node, the CLI and the demo, no driver."""
    modules = installed_modules(installed_distribution())
    assert modules, f'{PACKAGE} is installed without its file list (RECORD)'
    tops = sorted({name.split('.')[0] for name in modules})
    assert tops == [PACKAGE], f'installed top-level modules besides {PACKAGE}: {tops}'
    checkout = {'.'.join(p.relative_to(ROOT).with_suffix('').parts).replace('.__init__', '')
                for p in (ROOT / PACKAGE).rglob('*.py')}
    assert set(modules) == checkout, \
        'the installed package is not the one of this checkout (reinstall: ./run_tests.sh ' \
        f'does): only installed {sorted(set(modules) - checkout)}, ' \
        f'only here {sorted(checkout - set(modules))}'
    for name, path in sorted(modules.items()):
        assert not any(path.match(pattern) for pattern in DRIVER_FILES), f'{name} is a driver'
        assert not {'bench', 'tools', 'test'} & set(name.split('.')[1:]), name
        imports = imported_modules([path])
        assert not imports & {'pytest', 'hypothesis', '_pytest'}, \
            f'{name} imports {sorted(imports & {"pytest", "hypothesis", "_pytest"})}'
        assert not defined_names(path) & DRIVER_NAMES, \
            f'{name} defines {sorted(defined_names(path) & DRIVER_NAMES)} (a harness or runner)'
    # The markers do name the drivers (else the check above would prove nothing).
    drivers = set().union(*(defined_names(p) for p in driver_files()))
    assert DRIVER_NAMES <= drivers, sorted(DRIVER_NAMES - drivers)
    # One home for benchmarks: bench/ (with the section suite bench/suite/).
    assert (ROOT / 'bench' / 'suite' / '__init__.py').is_file()
    assert not (ROOT / PACKAGE / 'tools').exists()


ENVIRON_CHILD = """
import importlib
import importlib.metadata
import json
import os
import sys

dist = importlib.metadata.distribution('cellmap_planner')
names = sorted(n for n in json.loads(sys.argv[1]))
# Third-party packages first: what they do at import is theirs; only the package's own
# module code is measured.
for third in json.loads(sys.argv[2]):
    try:
        importlib.import_module(third)
    except ImportError:
        pass
changes = {}
for name in names + ['harness', 'run']:
    if name == 'harness':
        sys.path.insert(0, sys.argv[3])     # tools/: the drivers, from the checkout
    environ, path = dict(os.environ), list(sys.path)
    importlib.import_module(name)
    diff = sorted(k for k in set(environ) | set(os.environ) if environ.get(k) != os.environ.get(k))
    if diff or sys.path != path:
        changes[name] = {'environ': diff, 'sys.path': sys.path != path}
import cellmap_planner
print(json.dumps({'changes': changes, 'package': cellmap_planner.__file__}))
"""


@pytest.mark.slow
def test_importing_any_installed_module_leaves_the_environment_as_it_was(tmp_path):
    """Every installed module (and the drivers of tools/) imported in a fresh Python."""
    modules = installed_modules(installed_distribution())
    third = sorted(third_party(imported_modules(modules.values())))
    names = sorted(modules)
    if MISSING:     # no ROS here: the ROS adapter cannot be imported (the rest still is)
        names = [n for n in names if not n.startswith(f'{PACKAGE}.ros.')
                 or n == f'{PACKAGE}.ros.loopback']
    # -I and a folder of its own: the installed package, not the checkout's sources.
    proc = subprocess.run(
        [sys.executable, '-I', '-c', ENVIRON_CHILD, json.dumps(names),
         json.dumps(third), str(ROOT / 'tools')],
        cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert Path(report['package']).resolve().parent == modules[PACKAGE].resolve().parent \
        != ROOT / PACKAGE, report['package']
    assert report['changes'] == {}, \
        f'importing these changed os.environ or sys.path: {report["changes"]}'


# --- colcon build --------------------------------------------------------------------------

@pytest.mark.slow
def test_colcon_build_produces_the_ros2_run_layout(tmp_path):
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.exists():
        colcon = shutil.which('colcon')
        if colcon is None:
            pytest.skip('colcon is not installed (colcon-common-extensions, requirements.txt)')
    copy_sources(tmp_path / 'src' / PACKAGE)
    env = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))
    env.pop('COLCON_PREFIX_PATH', None)
    proc = subprocess.run(
        [str(colcon), '--log-base', 'log', 'build', '--base-paths', 'src',
         '--build-base', 'build', '--install-base', 'install',
         '--event-handlers', 'console_direct-', 'desktop_notification-'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f'colcon build failed:\n{proc.stdout}\n{proc.stderr}'

    prefix = tmp_path / 'install' / PACKAGE
    for script in console_scripts():
        path = prefix / 'lib' / PACKAGE / script
        assert path.is_file() and os.access(path, os.X_OK), f'no executable {path}'
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file()
    share = prefix / 'share' / PACKAGE
    assert filecmp.cmp(share / 'package.xml', ROOT / 'package.xml', shallow=False)
    for path in source_files('config'):
        assert (share / path).is_file(), f'colcon did not install {path}'
    for path in sorted((ROOT / 'launch').glob('*.launch.py')):
        assert (share / 'launch' / path.name).is_file()
