"""package.xml against what the package imports, runs and tests with.

rosdep installs what package.xml lists and nothing else, so every module the installed
package, its launch file and its tests import must be a dependency there (or be one of
the pip-only packages that package.xml names in a comment), and every dependency
listed must be used.
"""

from __future__ import annotations

import ast
import configparser
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from ament_index_python.packages import get_package_share_directory

import airmotor_sim
from airmotor_sim.harness.processes import PACKAGE

SOURCE = Path(__file__).resolve().parents[1]
SHARE = Path(get_package_share_directory(PACKAGE))
#: rosdep keys of the Python modules that are not ROS packages (a ROS package's
#: import name is its key).
PYTHON_KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy',
               'matplotlib': 'python3-matplotlib', 'yaml': 'python3-yaml',
               'pytest': 'python3-pytest', 'urdf_parser_py': 'urdfdom_py',
               'websockets': 'python3-websockets'}
#: No rosdep key: installed with pip (requirements.txt pins them; the README says so), by
#: import name and distribution name.
PIP_ONLY = {'rosbags': 'rosbags', 'numba': 'numba', 'foxglove': 'foxglove-sdk',
            'distributed': 'distributed'}
#: Used without an import: `ros2 launch` runs the shipped launch file, pytest.ini's
#: `timeout` needs the pytest-timeout plugin.
RUN_BY_TOOLS = {'ros2launch': 'exec_depend', 'python3-pytest-timeout': 'test_depend'}


def _manifest() -> dict[str, set[str]]:
    root = ElementTree.parse(SHARE / 'package.xml').getroot()
    return {tag: {e.text.strip() for e in root.iter(tag)}
            for tag in ('depend', 'exec_depend', 'test_depend', 'build_depend')}


def _imported(files: list[Path], local: set[str]) -> dict[str, str]:
    """Return {top-level module: a file importing it}, without stdlib and local modules."""
    found: dict[str, str] = {}
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top not in local:
                    found.setdefault(top, str(path))
    return found


def _key(module: str) -> str:
    return PYTHON_KEYS.get(module, module)


def _installed_imports() -> dict[str, str]:
    package = Path(airmotor_sim.__file__).parent
    assert package != SOURCE / PACKAGE, 'the tests must import the installed package'
    files = [*package.rglob('*.py'), *(SHARE / 'launch').glob('*.py')]
    return _imported(files, {PACKAGE})


def test_every_import_of_the_installed_package_is_an_exec_dependency() -> None:
    manifest = _manifest()
    run = manifest['exec_depend'] | manifest['depend']
    imports = _installed_imports()
    missing = {m: where for m, where in imports.items()
               if m not in PIP_ONLY and _key(m) not in run}
    assert not missing, f'imported but not in package.xml: {missing}'
    assert {'rcl_interfaces', 'launch', 'launch_ros'} <= imports.keys()
    # And nothing listed that is not used.
    used = {_key(m) for m in imports} | {k for k, tag in RUN_BY_TOOLS.items()
                                         if tag == 'exec_depend'}
    assert run - used == set()


def test_every_import_of_the_tests_is_a_dependency_and_the_tools_are_listed() -> None:
    manifest = _manifest()
    tests = sorted((SOURCE / 'test').glob('*.py'))
    local = {path.stem for path in tests} | {PACKAGE}
    imports = _imported(tests, local)
    listed = manifest['exec_depend'] | manifest['depend'] | manifest['test_depend']
    missing = {m: where for m, where in imports.items()
               if m not in PIP_ONLY and _key(m) not in listed}
    assert not missing, f'imported by the tests but not in package.xml: {missing}'
    for key, tag in RUN_BY_TOOLS.items():
        assert key in manifest[tag], (key, tag)
    pytest_ini = configparser.ConfigParser()
    pytest_ini.read(SOURCE / 'pytest.ini')
    assert pytest_ini['pytest']['timeout']           # what needs python3-pytest-timeout


def test_the_pip_only_packages_are_named_in_package_xml_and_pinned() -> None:
    text = (SHARE / 'package.xml').read_text()
    pins = {line.split('==')[0].lower() for line in
            (SOURCE / 'requirements.txt').read_text().splitlines() if '==' in line}
    for distribution in PIP_ONLY.values():
        assert distribution in text and distribution in pins, distribution
