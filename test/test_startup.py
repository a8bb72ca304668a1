"""Start-up: motor_node loads cached kernels first; on a cold cache it goes live at once.

A cold start has an empty kernel cache (``NUMBA_CACHE_DIR`` an empty directory, as on
the first start after an install): the node publishes on the plain-Python kernels while
a background process compiles them, says so once, and switches to them between two
ticks without missing a publication. A warm cache's kernels are loaded before the node
goes live. No time is asserted; bench/startup.py has the figures (time to the first
joint_states, largest interval).
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

import airmotor_sim
from airmotor_sim.driver.warmup import KERNELS_COMPILED, KERNELS_COMPILING
from airmotor_sim.harness.startup import measure_start
from airmotor_sim.physics.jit import COMPILED

#: Publish rate of the test.
PUBLISH_RATE = 20.0
PUBLISH_PERIOD = 1.0 / PUBLISH_RATE
RATE = ['-p', f'publish_rate:={PUBLISH_RATE}']
COMPILING = 'compiling the physics kernels, first start only'
SWITCHED = 'kernels: compiled from now on'
#: The longest a cold start may take to have its kernels compiled (a loaded machine).
COMPILE_TIMEOUT = 300.0

pytestmark = pytest.mark.skipif(not COMPILED, reason='the physics runs as plain Python: '
                                                     'nothing is compiled')


def _lines_with(output: str, text: str) -> list[int]:
    return [i for i, line in enumerate(output.splitlines()) if text in line]


_WARM_UP_AND_RUN = '''
import sys
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.driver.warmup import warm_up
from airmotor_sim.physics.jit import on_first_compile
from airmotor_sim.physics.params import MotorParams

config = NodeConfig()
for values in eval(sys.argv[1]):
    params = MotorParams(**values)
    compiled = []
    with on_first_compile(compiled.append):
        warm_up(params, config)
    print('warm-up compiled in', compiled[0] if compiled else None)
    # Then what a node does at run time, with other values: nothing may compile now.
    late = []
    with on_first_compile(late.append):
        runtime = MotorRuntime(params, config)
        now = 0
        for step, (a, b, load) in enumerate([(0.005, -0.005, 0.0), (-0.001, 0.003, 0.3),
                                             (0.0, 0.0, -0.5), (0.004, 0.0, 0.0)]):
            runtime.receive(Input.VALVE_A, a, now)
            runtime.receive(Input.VALVE_B, b, now)
            runtime.receive(Input.LOAD_TORQUE, load, now)
            for _ in range(400):
                runtime.tick(now)
                now += 1_000_000
            runtime.diagnostics(now)
            runtime.plant.cell_pressures()
            changed = params.replace(vane_transition=('conservative', 'paper')[step % 2],
                                     stiction_torque=0.1 * step, inertia=1e-3 + 1e-4 * step)
            runtime.request(changed, config.replace(max_step=5e-5))
        runtime.reset()
    print('then compiled', late)
'''
#: Motors whose loops must not compile after their warm-up: the default, another N and
#: pressure, the Fourier volumes, the cells.
MOTORS = [{}, {'vanes': 16, 'supply_pressure': 4e5}, {'vanes': 5, 'volume_model': 'fourier'},
          {'vanes': 12, 'volume_model': 'cells', 'tip_leakage': 1e-10, 'port_a_end': -0.4}]


def test_a_cold_start_publishes_while_it_compiles_then_switches_between_two_ticks(
        ros_context, tmp_path: Path) -> None:
    cache = {'NUMBA_CACHE_DIR': str(tmp_path / 'numba')}
    cold = measure_start(ros_context, RATE, env=cache, timeout=COMPILE_TIMEOUT)
    ready = _lines_with(cold.output, 'air motor ready')
    compiling = _lines_with(cold.output, COMPILING)
    switched = _lines_with(cold.output, SWITCHED)
    # Live first, then the compile line (once), then the switch (once).
    assert len(compiling) == len(switched) == 1 and ready, cold.output
    assert ready[0] < compiling[0] < switched[0], cold.output
    assert f'(cached in {tmp_path / "numba"}' in cold.output.splitlines()[compiling[0]]
    assert any((tmp_path / 'numba').rglob('*.nbi'))            # the cache was written
    assert KERNELS_COMPILING in cold.kernels and cold.kernels[-1] == KERNELS_COMPILED
    # It published on the plain kernels while they compiled (for more than a second: a
    # compile takes tens of seconds), and on the compiled ones after the switch.
    before = [stamp for stamp in cold.stamps if stamp <= cold.switch_stamp]
    after = [stamp for stamp in cold.stamps if stamp > cold.switch_stamp]
    assert len(before) > PUBLISH_RATE and len(after) > PUBLISH_RATE, cold
    assert cold.first_state < cold.compiled
    # Each state once and in order across the switch, and the switch costs no
    # publication: its interval is within a period of the longest other interval of
    # the same start (what the machine's load does to the loop anyway).
    intervals = np.diff(cold.stamps) * 1e-9
    assert intervals.min() > 0.0, cold
    at = len(before) - 1
    others = np.delete(intervals, at)
    assert intervals[at] <= others.max() + PUBLISH_PERIOD, cold
    # The next start loads them before it goes live: no compilation and no switch, the
    # compiled kernels from the first diagnostics on.
    warm = measure_start(ros_context, RATE, env=cache)
    assert COMPILING not in warm.output and SWITCHED not in warm.output, warm.output
    assert warm.kernels == (KERNELS_COMPILED,), warm.kernels
    assert np.diff(warm.stamps).min() > 0 and warm.states > PUBLISH_RATE, warm
    # The cache now holds what the node's warm-up compiled (a kernel its loop compiled
    # live would have left a gap of seconds above). Whatever a node's loop then does,
    # with other motors and values (the Fourier volumes and the cells too), compiles
    # nothing more: the warm-up covers it.
    result = subprocess.run(
        [sys.executable, '-P', '-c', _WARM_UP_AND_RUN, repr(MOTORS)], capture_output=True,
        text=True, timeout=240, env={**os.environ, **cache})
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[1::2] == ['then compiled []'] * len(MOTORS), lines


@pytest.mark.skipif(os.geteuid() != 0, reason='needs root to run as a user who cannot '
                                              'write the installed package')
def test_an_install_the_user_cannot_write_caches_in_the_user_wide_directory() -> None:
    # The installed package is root's (mode 755): user nobody cannot write its
    # __pycache__, so numba caches in $XDG_CACHE_HOME/numba, once.
    package = Path(airmotor_sim.__file__).parent
    assert package.stat().st_uid == 0 and not package.stat().st_mode & 0o002
    # nobody must reach the install and the venv: a checkout made with mktemp -d (mode
    # 700) is not, so its folders get o+x (search only, no read or write) for the test.
    opened = list(dict.fromkeys(folder for path in (package, Path(sys.prefix))
              for folder in (path, *path.parents)
              if not folder.stat().st_mode & stat.S_IXOTH))
    for folder in opened:
        folder.chmod(folder.stat().st_mode | stat.S_IXOTH)
    try:
        _run_as_nobody_twice()
    finally:
        for folder in opened:
            folder.chmod(folder.stat().st_mode & ~stat.S_IXOTH)


#: One small kernel compiled: where numba caches is decided per kernel by the same rule
#: for all of them, so one shows where all go (a whole warm-up takes half a minute).
_COMPILE_ONE = '''
from airmotor_sim.physics.flow import mass_flow
from airmotor_sim.physics.jit import on_first_compile
from airmotor_sim.physics.model import AirMotorModel
from airmotor_sim.physics.params import MotorParams

valve = AirMotorModel(MotorParams()).valve_a.constants
compiled = []
with on_first_compile(compiled.append):
    mass_flow(valve, 0.002, 3e5)
print('compiled in', compiled[0] if compiled else None)
'''


def _run_as_nobody_twice() -> None:
    with tempfile.TemporaryDirectory() as home:
        os.chmod(home, 0o777)
        env = {key: value for key, value in os.environ.items() if key != 'NUMBA_CACHE_DIR'}
        env['XDG_CACHE_HOME'] = home
        nobody = ['setpriv', '--reuid=65534', '--regid=65534', '--clear-groups',
                  sys.executable, '-P', '-c', _COMPILE_ONE]
        first, second = (subprocess.run(nobody, capture_output=True, text=True, timeout=240,
                                         env=env) for _ in range(2))
    assert first.returncode == 0, first.stderr
    assert f'compiled in {home}/numba/' in first.stdout, first.stdout
    assert second.returncode == 0, second.stderr
    assert 'compiled in None' in second.stdout                   # paid once per user
