"""Each package's package.xml declares what its code imports, and its setup.py installs it.

ROS-free: the sources are parsed with ``ast`` (nothing is imported). For every package under
``src/``, every module of ``src/<pkg>/<pkg>/`` counts, with every import anywhere in it (module
level, inside functions -- lazy imports run too --, under ``try``), plus

* ``importlib.import_module('name')`` and ``__import__('name')`` with a literal name;
* interface type names written as literals (``'sensor_msgs/msg/JointState'``): the contract
  imports those by name (``hsv_msgs_py.topics.message_class``), so they are runtime imports of
  the package that names them (a subscription, a replayed bag, a recorded topic).

Imports are mapped to rosdep keys by :data:`KEYS` (stdlib modules are ignored), and the set must
equal the package's ``<exec_depend>`` keys: nothing imported undeclared, nothing declared unused.
Imports of the package's tests (``src/<pkg>/test/``) must be covered by its exec and test
dependencies. A module root missing from :data:`KEYS` fails the test: add it, with its rosdep key.
"""
from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'setup.py').is_file())
VERSION = '0.2.0'

# Imported module (the longest dotted prefix listed wins) -> rosdep key. ROS packages map to
# themselves. Libraries with a rosdistro key use it; those without one (rosbags, ambiance,
# backports.zstd, foxglove-sdk, dask, mcap) use rosdistro's pip-key naming "python3-NAME-pip"
# (rosdep/python.yaml), NAME being the PyPI name (see the comment in each package.xml).
ROS_PACKAGES = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'std_srvs',
                'diagnostic_msgs', 'sensor_msgs', 'trajectory_msgs', 'rosgraph_msgs',
                'ament_index_python', 'launch', 'launch_ros')
KEYS: dict[str, str | None] = {
    **{name: name for name in ROS_PACKAGES},
    **{name: name for name in PACKAGES},
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'numba': 'python3-numba',
    'pytest': 'python3-pytest',
    'rosbags': 'python3-rosbags-pip',
    'ambiance': 'python3-ambiance-pip',
    'backports.zstd': 'python3-backports-zstd-pip',
    'foxglove': 'python3-foxglove-sdk-pip',
    'dask': 'python3-dask-pip',
    'distributed': 'python3-distributed-pip',
    'mcap': 'python3-mcap-pip',
    'compression': None,        # stdlib from Python 3.14 (compression.zstd), the fallback
}
INTERFACE_TYPE = re.compile(r'^([a-z][a-z0-9_]*)/(?:msg|srv|action)/[A-Z][A-Za-z0-9]*$')


def _key(module: str) -> str | None:
    """The rosdep key of an imported module (None: stdlib); KeyError when it is unknown."""
    parts = module.split('.')
    for n in range(len(parts), 0, -1):
        if '.'.join(parts[:n]) in KEYS:
            return KEYS['.'.join(parts[:n])]
    if parts[0] in sys.stdlib_module_names:
        return None
    raise KeyError(module)


def _imported(tree: ast.AST) -> set[str]:
    """Absolute module names a module imports (relative imports stay inside the package)."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            # 'from backports import zstd' imports backports.zstd (a namespace package).
            names.update(f'{node.module}.{alias.name}' for alias in node.names)
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and (getattr(node.func, 'attr', None) == 'import_module'
                   or getattr(node.func, 'id', None) == '__import__')):
            names.add(node.args[0].value)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            match = INTERFACE_TYPE.match(node.value)
            if match:
                names.add(match.group(1))
    return names


def _keys_of(directory: Path, own: str, local: set[str] = frozenset()) -> dict[str, set[str]]:
    """rosdep key -> the files importing it (own package, stdlib and ``local`` left out)."""
    found: dict[str, set[str]] = {}
    unknown: dict[str, set[str]] = {}
    for path in sorted(directory.rglob('*.py')):
        rel = str(path.relative_to(SRC))
        for module in _imported(ast.parse(path.read_text(encoding='utf-8'), rel)):
            if module.split('.')[0] in local:
                continue
            try:
                key = _key(module)
            except KeyError:
                unknown.setdefault(module, set()).add(rel)
                continue
            if key is not None and key != own:
                found.setdefault(key, set()).add(rel)
    assert not unknown, (f'{own}: imports with no rosdep key in test_packaging.KEYS '
                         f'(add them): {unknown}')
    return found


def _manifest(pkg: str) -> ET.Element:
    path = SRC / pkg / 'package.xml'
    assert path.is_file(), f'{pkg}: no package.xml'
    return ET.parse(path).getroot()


def _depends(root: ET.Element, tag: str) -> list[str]:
    return [(e.text or '').strip() for e in root.findall(tag)]


def _setup_call(pkg: str) -> dict[str, ast.expr]:
    """The keyword arguments of setup(...) in src/<pkg>/setup.py, and its module constants."""
    tree = ast.parse((SRC / pkg / 'setup.py').read_text(encoding='utf-8'))
    consts = {t.id: n.value.value for n in tree.body if isinstance(n, ast.Assign)
              for t in n.targets if isinstance(t, ast.Name) and isinstance(n.value, ast.Constant)}
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, 'id', getattr(n.func, 'attr', None)) == 'setup']
    assert len(calls) == 1, f'{pkg}: setup.py has {len(calls)} setup() calls'
    return {'__consts__': consts, **{k.arg: k.value for k in calls[0].keywords if k.arg}}


def _literal(node: ast.expr, consts: dict) -> object:
    """Evaluate a setup.py expression made of literals, the module's constants and '+'."""
    if isinstance(node, ast.Name):
        return consts[node.id]
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        return _literal(node.left, consts) + _literal(node.right, consts)
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_literal(e, consts) for e in node.elts]
    if isinstance(node, ast.Dict):
        return {_literal(k, consts): _literal(v, consts) for k, v in zip(node.keys, node.values)}
    return ast.literal_eval(node)


def test_every_package_is_checked():
    assert PACKAGES == ['hsv_bag', 'hsv_bringup', 'hsv_controller', 'hsv_design', 'hsv_eso',
                        'hsv_msgs_py', 'hsv_plant', 'hsv_reference', 'hsv_studies', 'hsv_testing']


@pytest.mark.parametrize('pkg', PACKAGES)
def test_manifest_is_a_format_3_ament_python_package(pkg):
    root = _manifest(pkg)
    assert root.tag == 'package' and root.get('format') == '3', f'{pkg}: not format 3'
    assert root.findtext('name') == pkg, f'{pkg}: <name> is {root.findtext("name")!r}'
    assert root.findtext('export/build_type') == 'ament_python', f'{pkg}: build_type'
    assert root.findtext('license') == 'Apache-2.0', f'{pkg}: license'
    assert root.find('maintainer') is not None, f'{pkg}: no maintainer'
    for tag in ('exec_depend', 'test_depend'):
        deps = _depends(root, tag)
        duplicates = sorted({d for d in deps if deps.count(d) > 1})
        assert not duplicates, f'{pkg}: <{tag}> listed twice: {duplicates}'


# Imports that the caller provides and that cannot be declared: hsv_testing.laws checks a law
# of hsv_controller's law interface, so whoever calls it has hsv_controller (and hsv_msgs_py
# under it); every package's tests depend on hsv_testing, so declaring them would be a cycle.
CALLER_PROVIDED = {'hsv_testing': {'hsv_controller': {'hsv_testing/hsv_testing/laws.py'},
                                   'hsv_msgs_py': {'hsv_testing/hsv_testing/laws.py'}}}


@pytest.mark.parametrize('pkg', PACKAGES)
def test_exec_depends_equal_what_the_code_imports(pkg):
    imported = _keys_of(SRC / pkg / pkg, pkg)
    declared = set(_depends(_manifest(pkg), 'exec_depend'))
    provided = CALLER_PROVIDED.get(pkg, {})
    missing = {key: sorted(files) for key, files in sorted(imported.items())
               if key not in declared and not files <= provided.get(key, set())}
    unused = sorted(declared - set(imported))
    assert not missing, (f'{pkg}: imported but not an <exec_depend> in '
                         f'src/{pkg}/package.xml: {missing}')
    assert not unused, (f'{pkg}: <exec_depend> in src/{pkg}/package.xml that its code does '
                        f'not import: {unused}')


# Test imports that cannot be declared: hsv_plant depends on hsv_msgs_py, so a test dependency
# back would be a cycle colcon refuses. (The test belongs in hsv_plant's tests.)
UNDECLARABLE_TEST_IMPORTS = {'hsv_msgs_py': {'hsv_plant'}}


@pytest.mark.parametrize('pkg', PACKAGES)
def test_test_imports_are_exec_or_test_depends(pkg):
    test_dir = SRC / pkg / 'test'
    if not test_dir.is_dir():
        pytest.skip(f'{pkg} has no tests')
    local = {p.stem for p in test_dir.rglob('*.py')}
    imported = _keys_of(test_dir, pkg, local)
    root = _manifest(pkg)
    declared = set(_depends(root, 'exec_depend')) | set(_depends(root, 'test_depend'))
    allowed = declared | UNDECLARABLE_TEST_IMPORTS.get(pkg, set())
    missing = {key: sorted(files) for key, files in sorted(imported.items())
               if key not in allowed}
    assert not missing, (f'{pkg}: its tests import, undeclared (add a <test_depend> to '
                         f'src/{pkg}/package.xml): {missing}')
    test_only = set(_depends(root, 'test_depend')) - {'python3-pytest'}
    unused = sorted(test_only - set(imported))
    assert not unused, f'{pkg}: <test_depend> its tests do not import: {unused}'
    assert 'python3-pytest' in _depends(root, 'test_depend'), f'{pkg}: no python3-pytest'


def test_package_dependencies_have_no_cycle():
    deps = {pkg: {d for d in _depends(_manifest(pkg), 'exec_depend')
                  + _depends(_manifest(pkg), 'test_depend') if d in PACKAGES}
            for pkg in PACKAGES}
    done: set[str] = set()

    def visit(pkg: str, path: tuple[str, ...]) -> None:
        assert pkg not in path, f'dependency cycle: {" -> ".join(path + (pkg,))}'
        if pkg not in done:
            for dep in sorted(deps[pkg]):
                visit(dep, path + (pkg,))
            done.add(pkg)

    for pkg in PACKAGES:
        visit(pkg, ())


@pytest.mark.parametrize('pkg', PACKAGES)
def test_setup_py_matches_the_manifest_and_installs_it(pkg):
    setup = _setup_call(pkg)
    consts = setup['__consts__']
    assert _literal(setup['name'], consts) == pkg, f'{pkg}: setup.py name'
    version = _literal(setup['version'], consts)
    manifest_version = _manifest(pkg).findtext('version')
    assert version == manifest_version == VERSION, (
        f'{pkg}: setup.py version {version!r}, package.xml version {manifest_version!r}')
    assert (SRC / pkg / 'resource' / pkg).is_file(), f'{pkg}: no resource/{pkg} marker'
    data_files = {dest: files for dest, files in _literal(setup['data_files'], consts)}
    marker = data_files.get('share/ament_index/resource_index/packages', [])
    assert f'resource/{pkg}' in marker, (
        f'{pkg}: setup.py data_files does not install resource/{pkg} to '
        f'share/ament_index/resource_index/packages')
    assert 'package.xml' in data_files.get(f'share/{pkg}', []), (
        f'{pkg}: setup.py data_files does not install package.xml to share/{pkg}')
    for dest, files in data_files.items():
        for name in files:
            assert (SRC / pkg / name).is_file(), f'{pkg}: data_files {dest}: no file {name}'


@pytest.mark.parametrize('pkg', PACKAGES)
def test_setup_py_declares_pytest_so_colcon_test_runs_the_tests(pkg):
    # colcon test runs pytest only for packages whose setup() names it as a test requirement
    # (colcon_core.task.python.test.pytest: tests_require or extras_require['test']); without
    # it colcon falls back to unittest, which finds none of these tests ("Ran 0 tests").
    setup = _setup_call(pkg)
    consts = setup['__consts__']
    tests_require = _literal(setup['tests_require'], consts) if 'tests_require' in setup else []
    extras = _literal(setup['extras_require'], consts) if 'extras_require' in setup else {}
    requirements = list(tests_require) + [r for group in ('test', 'tests', 'testing')
                                          for r in extras.get(group, [])]
    assert any(re.split(r'[ <>=!\[;]', r)[0] == 'pytest' for r in requirements), (
        f"{pkg}: setup.py has no extras_require={{'test': ['pytest']}} (or tests_require): "
        f'colcon test would run none of src/{pkg}/test')


@pytest.mark.parametrize('pkg', PACKAGES)
def test_setup_cfg_puts_console_scripts_where_ros2_run_looks(pkg):
    text = (SRC / pkg / 'setup.cfg').read_text(encoding='utf-8')
    for section in ('develop', 'install'):
        assert re.search(rf'\[{section}\][^\[]*=\s*\$base/lib/{pkg}\s', text + '\n'), (
            f'{pkg}: setup.cfg [{section}] does not install scripts to $base/lib/{pkg}')


def test_the_fastdds_profile_is_package_data_of_hsv_bringup():
    setup = _setup_call('hsv_bringup')
    package_data = _literal(setup['package_data'], setup['__consts__'])
    assert 'config/*.xml' in package_data['hsv_bringup']
    assert (SRC / 'hsv_bringup' / 'hsv_bringup' / 'config' / 'fastdds_localhost.xml').is_file()
