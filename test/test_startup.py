"""Start-up: the physics kernels are compiled (or loaded) before motor_node goes live.

A cold start has an empty kernel cache (``NUMBA_CACHE_DIR`` an empty directory, as on
the first start after an install): the node says once that it compiles, then publishes
without a gap. No time is asserted but the gap rule; bench/startup.py has the figures.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

import airmotor_sim
from airmotor_sim.harness.startup import measure_start
from airmotor_sim.physics.jit import COMPILED

#: Publish rate of the test: 3 periods (150 ms) are far below a compile (seconds) and
#: above what a tick waits for its core on a loaded 2-core machine (up to some 40 ms).
PUBLISH_RATE = 20.0
PUBLISH_PERIOD = 1.0 / PUBLISH_RATE
RATE = ['-p', f'publish_rate:={PUBLISH_RATE}']
COMPILING = 'compiling the physics kernels, first start only'

pytestmark = pytest.mark.skipif(not COMPILED, reason='the physics runs as plain Python: '
                                                     'nothing is compiled')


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


def test_a_cold_start_compiles_first_then_publishes_without_a_gap_and_never_compiles_again(
        ros_context, tmp_path: Path) -> None:
    cache = {'NUMBA_CACHE_DIR': str(tmp_path / 'numba')}
    cold = measure_start(ros_context, RATE, env=cache)
    lines = cold.output.splitlines()
    compiling = [i for i, line in enumerate(lines) if COMPILING in line]
    ready = [i for i, line in enumerate(lines) if 'air motor ready' in line]
    assert len(compiling) == 1 and ready and compiling[0] < ready[0], cold.output
    assert f'(cached in {tmp_path / "numba"}' in lines[compiling[0]]
    assert any((tmp_path / 'numba').rglob('*.nbi'))            # the cache was written
    assert cold.states > PUBLISH_RATE          # 2 s watched
    assert cold.largest_gap <= 3 * PUBLISH_PERIOD, cold
    # The next start loads them: no compilation, no gap either.
    warm = measure_start(ros_context, RATE, env=cache)
    assert COMPILING not in warm.output
    assert warm.largest_gap <= 3 * PUBLISH_PERIOD, warm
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
