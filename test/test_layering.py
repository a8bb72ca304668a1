"""The package's architecture as a rule: who may import whom, and what each part needs.

The layers, lowest first (a module imports only from its own layer or below):

    config_schema, interfaces             rules of configuration values, ROS names
    physics                               the model; numpy/scipy/numba only
    control, driver, recording            PID and speed loop; real-time runtime; bags
    offline                               simulate, batch, compare, soak, accuracy, figures
    evaluation, characteristics           closed-loop scenarios, runners and figures;
                                          catalogue characteristics and calibration
    cli, __main__, __init__               the offline command line and the package API
    ros                                   everything that imports rclpy
    harness                               processes, scenario driver, demo

Checked twice: statically over every module's imports (including those inside
functions), and by importing modules in a fresh interpreter with rclpy (and, for the
physics, rosbags and matplotlib) made unimportable. Only live_view imports the optional
foxglove-sdk.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import airmotor_sim
from airmotor_sim.offline.simulate import simulate, write_csv
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

PACKAGE_DIR = Path(airmotor_sim.__file__).resolve().parent

#: Layer of each part of the package (the first component under airmotor_sim).
LAYERS = {
    'config_schema': 0, 'interfaces': 0,
    'physics': 1,
    'control': 2, 'driver': 2, 'recording': 2,
    'offline': 3,
    'evaluation': 4, 'characteristics': 4,
    'cli': 5, '__main__': 5, '__init__': 5,
    'ros': 6,
    'harness': 7,
}
#: Imports across parts of one layer that are allowed (everything else is not).
SIDEWAYS = {('__main__', 'cli')}
#: Parts with a narrower rule than their layer's.
FORBIDDEN = {
    'control': {'physics'},     # a controller sees measurements, not the model
    'recording': {'physics'},
}
#: Third-party packages each part must not import.
FORBIDDEN_THIRD_PARTY = {
    'config_schema': {'numpy', 'rclpy', 'rosbags', 'matplotlib'},
    'interfaces': {'numpy', 'rclpy', 'rosbags', 'matplotlib'},
    'physics': {'rclpy', 'rosbags', 'matplotlib'},
    'control': {'rclpy', 'rosbags', 'matplotlib'},
    'driver': {'rclpy', 'rosbags', 'matplotlib'},
    'recording': {'rclpy'},
    'offline': {'rclpy', 'rosbags'},
    'evaluation': {'rclpy', 'rosbags', 'matplotlib'},
    'characteristics': {'rclpy', 'rosbags'},
    'cli': {'rclpy'},
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE_DIR.parent).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(path): path for path in sorted(PACKAGE_DIR.rglob('*.py'))}


def _part(module: str) -> str:
    parts = module.split('.')
    if len(parts) == 1:
        return '__init__'
    return parts[1]


def _imports(path: Path, module: str) -> set[str]:
    """Every module named by an import statement anywhere in the file, absolute."""
    tree = ast.parse(path.read_text())
    package = module if path.name == '__init__.py' else module.rpartition('.')[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(anchor + ([base] if base else []))
            found.add(base)
            # "from airmotor_sim.physics import flow" names the module physics.flow
            found.update(f'{base}.{alias.name}' for alias in node.names)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: {imported for imported in _imports(path, name) if imported in modules}
            for name, path in modules.items()}


def test_the_tree_is_split_into_the_documented_parts() -> None:
    parts = {_part(name) for name in _modules()}
    assert parts == set(LAYERS)


def test_no_module_imports_from_a_higher_layer_or_a_forbidden_part() -> None:
    wrong = []
    for module, imported in _graph().items():
        source = _part(module)
        for target in imported:
            destination = _part(target)
            if destination == '__init__' or destination == source:
                continue
            higher = LAYERS[destination] > LAYERS[source]
            sideways = (LAYERS[destination] == LAYERS[source]
                        and (source, destination) not in SIDEWAYS)
            if higher or sideways or destination in FORBIDDEN.get(source, ()):
                wrong.append(f'{module} imports {target}')
    assert not wrong, '\n'.join(sorted(wrong))


def test_no_import_cycle() -> None:
    graph = _graph()
    # Package __init__ modules are imported by their children implicitly; an explicit
    # import of a child by the package's __init__ is not a cycle of modules.
    edges = {m: {t for t in targets if not m.startswith(t + '.')} for m, targets in graph.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for target in sorted(edges[node]):
            if state.get(target) == 1:
                return stack[stack.index(target):] + [target]
            if target not in state:
                cycle = visit(target)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = 2
        return None

    for module in sorted(edges):
        if module not in state:
            cycle = visit(module)
            assert cycle is None, ' -> '.join(cycle)


def test_no_part_imports_a_third_party_package_it_must_not() -> None:
    wrong = []
    for name, path in _modules().items():
        banned = FORBIDDEN_THIRD_PARTY.get(_part(name), set())
        for imported in _imports(path, name):
            if imported.split('.')[0] in banned:
                wrong.append(f'{name} imports {imported}')
    assert not wrong, '\n'.join(sorted(wrong))


_BLOCKER = '''
import importlib.abc, importlib, sys
BLOCKED = set(sys.argv[1].split(','))
class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in BLOCKED:
            raise ImportError(f'{name} is blocked by the layering test')
        return None
sys.meta_path.insert(0, Blocker())
failed = []
for module in filter(None, sys.argv[2].split(',')):
    try:
        importlib.import_module(module)
    except ImportError as exc:
        failed.append(f'{module}: {exc}')
print('\\n'.join(failed))
if failed:
    sys.exit(1)
exec(sys.argv[3])
'''


def _import_without(blocked: set[str], modules: list[str],
                    then: str = '') -> subprocess.CompletedProcess:
    """Import ``modules`` in a fresh interpreter where ``blocked`` cannot be imported,
    then run the code ``then`` there."""
    return subprocess.run([sys.executable, '-P', '-c', _BLOCKER, ','.join(sorted(blocked)),
                           ','.join(modules), then], capture_output=True, text=True,
                          timeout=120, env={**os.environ, 'NUMBA_DISABLE_JIT': '1'})


def test_everything_outside_ros_and_harness_imports_without_rclpy_and_foxglove() -> None:
    modules = [m for m in _modules() if _part(m) not in ('ros', 'harness', '__main__')]
    result = _import_without({'rclpy', 'foxglove'}, modules)
    assert result.returncode == 0, result.stdout + result.stderr


def test_only_live_view_imports_the_optional_foxglove_sdk() -> None:
    # Without foxglove-sdk everything works but live_view, which says how to get it
    # (test_live_view.py runs it so).
    importers = {name for name, path in _modules().items()
                 if any(imported.split('.')[0] == 'foxglove' for imported in _imports(path, name))}
    assert importers == {'airmotor_sim.ros.live_view'}


def test_physics_imports_without_rclpy_rosbags_and_matplotlib() -> None:
    modules = [m for m in _modules() if _part(m) == 'physics']
    result = _import_without({'rclpy', 'rosbags', 'matplotlib'}, modules)
    assert result.returncode == 0, result.stdout + result.stderr


def test_summarising_a_csv_run_needs_no_rosbags(tmp_path: Path) -> None:
    csv = tmp_path / 'run.csv'
    write_csv(simulate(MotorParams(), ValveCommand(0.003, -0.003), 0.05), csv)
    result = _import_without({'rosbags', 'rclpy'}, [], (
        'from airmotor_sim.recording.runs import format_run_summary, load_run\n'
        f'print(format_run_summary(load_run({str(csv)!r})))'))
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'speed' in result.stdout


def test_the_blocker_really_blocks() -> None:
    # Without this, a blocker that never fires would make the tests above pass vacuously.
    assert importlib.util.find_spec('rclpy') is not None
    result = _import_without({'rclpy'}, ['airmotor_sim.ros.support'])
    assert result.returncode == 1 and 'rclpy' in result.stdout
