"""The compiled fast path (numba) against the plain-Python path of the same code."""

import json
import subprocess
import sys

import numpy as np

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
