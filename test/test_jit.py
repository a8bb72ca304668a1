"""The compiled fast path (numba) against the plain-Python path of the same code."""

import json
import os
import subprocess
import sys

import numpy as np

from airmotor_sim.driver.warmup import KERNELS_COMPILED
from airmotor_sim.physics import jit

RUN = '''
import json, sys
if sys.argv[1] == 'plain':
    sys.modules['numba'] = None          # as if numba were not installed
from airmotor_sim.physics import jit
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams
from airmotor_sim.offline.simulate import simulate
rows = []
for params in (MotorParams(vanes=5, vane_transition='conservative'),
               MotorParams(vanes=8, volume_model='fourier', fourier_harmonics=6),
               MotorParams(vanes=5, volume_model='cells', tip_leakage=1e-10)):
    result = simulate(params, ValveCommand(0.003, -0.002, 0.2), 0.08)
    rows += [list(map(float, result[c])) for c in ('omega', 'p_a', 'p_b')]
    rows += [list(map(float, result[c])) for c in result.columns if c.startswith('p_cell_')]
print(json.dumps({'compiled': jit.COMPILED, 'rows': rows}))
'''


def run_in_subprocess(mode: str) -> dict:
    proc = subprocess.run([sys.executable, '-c', RUN, mode], capture_output=True, text=True,
                          timeout=300, check=True)
    return json.loads(proc.stdout)


def test_package_works_without_numba_and_matches_the_compiled_path() -> None:
    plain = run_in_subprocess('plain')
    assert plain['compiled'] is False
    fast = run_in_subprocess('fast')
    assert fast['compiled'] is jit.COMPILED
    for plain_column, fast_column in zip(plain['rows'], fast['rows']):
        np.testing.assert_allclose(fast_column, plain_column, rtol=1e-10)
    assert max(plain['rows'][0]) > 10.0 and max(plain['rows'][3]) > 10.0   # both spun
    assert max(plain['rows'][6]) > 10.0 and len(plain['rows']) == 3 + 3 + 3 + 5   # cells


SWITCH = '''
import json
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.driver.warmup import switch_to_compiled, warm_up
from airmotor_sim.physics import jit
from airmotor_sim.physics.params import MotorParams

params, config = MotorParams(vanes=5), NodeConfig()
warm_up(params, config)                 # the compiled kernels are loaded, as the node's are
PERIOD = 10_000_000                     # a batched tick per publication, ns
SWITCH_TICK, TICKS = 70, 150


def run(switch: bool) -> dict:
    """Drive a runtime forward then back; with ``switch``, on the plain kernels until
    SWITCH_TICK, then switched as the node switches."""
    wall = [0]
    if switch:
        jit.use_plain()
    runtime = MotorRuntime(params, config, wall_clock=lambda: wall[0])
    compiled_while_plain, states = [], []
    with jit.on_first_compile(compiled_while_plain.append):
        for tick in range(TICKS):
            now = tick * PERIOD
            wall[0] = now
            if tick == SWITCH_TICK and switch:
                before = runtime.state
                switch_to_compiled(runtime)
                states.append(['kept', runtime.state == before])
            opening = 0.004 if tick < TICKS // 2 else -0.004
            runtime.receive(Input.VALVE_A, opening, now)
            runtime.receive(Input.VALVE_B, -opening, now)
            runtime.tick(now)
            states.append([runtime.state.t, *runtime.state.x])
    kernel = type(runtime.plant.integrator._kernel).__name__
    return {'states': states, 'compiled_while_plain': compiled_while_plain, 'kernel': kernel,
            'mode': runtime.state.mode.sector}


print(json.dumps({'compiled': run(False), 'switched': run(True)}))
'''


def test_switching_from_the_plain_to_the_compiled_kernels_between_ticks_changes_nothing() -> (
        None):
    if not jit.COMPILED:
        return                              # one variant only: nothing to switch
    proc = subprocess.run([sys.executable, '-c', SWITCH], capture_output=True, text=True,
                          timeout=300, check=True)
    runs = json.loads(proc.stdout)
    compiled, switched = runs['compiled']['states'], runs['switched']['states']
    kept = switched.pop(70)                 # SWITCH_TICK: the state at the switch
    assert kept == ['kept', True]
    # The plain kernels called no compiled code (nothing compiled, nothing to load).
    assert runs['switched']['compiled_while_plain'] == []
    # After the switch the integrator calls the compiled entry point, as a node's does.
    assert runs['switched']['kernel'] == runs['compiled']['kernel'] != 'Kernel'
    np.testing.assert_allclose(np.array(switched), np.array(compiled), rtol=1e-9, atol=1e-12)
    speeds = np.array(compiled)[:, 2]
    assert speeds.max() > 10.0 and speeds.min() < -10.0          # it turned both ways


COLD_THEN_WARM = '''
import json
import threading
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.warmup import (BackgroundCompile, start_plain, switch_to_compiled,
                                        warm_up_if_cached)
from airmotor_sim.physics import jit
from airmotor_sim.physics.params import MotorParams

assert start_plain()                    # a fresh process, as a node's own
params, config = MotorParams(), NodeConfig()        # validated on the plain kernels
compiled = []
with jit.on_first_compile(compiled.append):
    plain = warm_up_if_cached(params, config)
result = {'plain': plain, 'compiled_in_force': jit.compiled_in_force(),
          'compiled_here': compiled}
if plain:                               # what the node does on a cold cache
    done, failures = threading.Event(), []
    background = BackgroundCompile(params, config, lambda where: None, done.set,
                                   lambda reason: (failures.append(reason), done.set()))
    background.start()
    done.wait(600.0)
    switch_to_compiled(None)
    result.update(failures=failures, status=background.status,
                  after_switch=jit.compiled_in_force())
print(json.dumps(result))
'''


def test_a_warm_cache_is_loaded_before_going_live_a_cold_one_compiled_in_a_child(
        tmp_path) -> None:
    if not jit.COMPILED:
        return                              # one variant only: nothing to load
    env = {**os.environ, 'NUMBA_CACHE_DIR': str(tmp_path)}

    def start() -> dict:
        proc = subprocess.run([sys.executable, '-P', '-c', COLD_THEN_WARM], env=env,
                              capture_output=True, text=True, timeout=900, check=True)
        return json.loads(proc.stdout.splitlines()[-1])

    cold = start()
    # Cold: the probe stopped at the first kernel, compiled and cached nothing; the
    # plain kernels stayed in force while the child compiled, then the compiled ones
    # were loaded here (from the cache the child filled) and switched to.
    assert cold['plain'] and not cold['compiled_in_force'], cold
    assert cold['failures'] == [] and cold['status'] == KERNELS_COMPILED, cold
    assert cold['after_switch']
    assert any(tmp_path.rglob('*.nbi'))
    # Warm: everything loaded before going live, nothing compiled in this process.
    warm = start()
    assert warm == {'plain': False, 'compiled_in_force': True, 'compiled_here': []}, warm


def test_an_operation_by_state_runs_the_implementation_of_its_state_kind() -> None:
    from airmotor_sim.physics.integrators import axpy, interpolate

    ones = (1.0,) * 12
    assert axpy(ones, 2.0, ones) == (3.0,) * 12                        # the lumped tuple
    np.testing.assert_array_equal(axpy(np.ones(3), 2.0, np.ones(3)), np.full(3, 3.0))
    # The cubic Hermite interpolant of a tuple and of an array agree slot by slot.
    x0, x1, k0, k1 = (np.linspace(0.0, 1.0, 12) * s for s in (1.0, 2.0, -3.0, 0.5))
    as_tuple = interpolate(tuple(x0), tuple(x1), tuple(k0), tuple(k1), 0.1, 0.3)
    np.testing.assert_allclose(interpolate(x0, x1, k0, k1, 0.1, 0.3), as_tuple, rtol=1e-15)
