"""Compile (or load) the physics kernels of a node's loop: before it goes live, or beside it.

numba compiles a kernel at its first call, which takes seconds on a cold cache (the
first start after an install or after a change of the physics sources). A loop that
called a kernel not compiled yet would freeze while it compiles. :func:`warm_up` runs
everything the node's loop runs, on a throwaway
:class:`~airmotor_sim.driver.runtime.MotorRuntime`, so that the loop never compiles:
both valves forward (breakaway from stiction, vane passages), then reversed (the rotor
stops, sticks and turns back), a load torque, the diagnostics report, a parameter
change, a reset, for each vane transition (which can be changed at run time) and on the
simulated clock as well as the node clock, and with ``volume_model: cells`` the cell
pressures of the ``cell_pressures`` topic.

A node of its own process (:func:`start_plain`) first runs :func:`warm_up_if_cached`:
where numba's cache holds every kernel (every start but the first after an install or a
change of the physics sources) the compiled kernels are loaded then, in about a second,
before the node goes live, as before. Only on a cold cache does the node not wait
(:class:`BackgroundCompile`): it goes live on the plain variants of the kernels
(:func:`airmotor_sim.physics.jit.use_plain`, about a millisecond a tick at the defaults,
a tenth of a publish period) while a child process runs :func:`warm_up`, which compiles
into numba's cache, and reports the signatures it made. The node then loads those from
the now warm cache in a thread of its own, one signature at a time (some 50 ms in all,
the loop ticking in between), and switches to the compiled variants between two ticks.
The compilation is in another process because it holds the interpreter lock for long
stretches: a thread of the node compiling would stall its physics thread for tenths of
a second at a time.

The kernels' types depend on the model's structure (``vanes``, ``volume_model``,
``fourier_harmonics``), not on its values, so the warm-up runs the default motor with
the node's structure, which is sure to move; the node's own parameters only if that
combination is not a valid motor.

Run as ``python -m airmotor_sim.driver.warmup REPORT`` it is that child (at the lowest
priority of normal scheduling, so that the node's loop keeps its core): the motor and
the loop settings as JSON on stdin (``{"params": ..., "config": ...}``), a line
``compiling DIR`` on stdout when the first kernel starts compiling (DIR where it is
cached, ``None``: nowhere), the pickled :func:`~airmotor_sim.physics.jit.signatures`
written to REPORT.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import tempfile
import threading
import time
from functools import partial
from pathlib import Path
from typing import Callable, Sequence

import airmotor_sim
from airmotor_sim.config_schema import ParameterError
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.physics import jit
from airmotor_sim.physics.jit import COMPILED
from airmotor_sim.physics.params import VANE_TRANSITIONS, MotorParams

#: Valve opening of the warm-up, m, and the time driven in each direction, s.
OPENING = 0.002
DRIVE_TIME = 0.3
#: What the child prints when its first kernel starts compiling (then the directory).
COMPILING = 'compiling'
#: The child's niceness increment: the lowest priority of normal scheduling.
NICENESS = 19

#: The stages of the kernels in a node, as its diagnostics report them (``kernels``).
KERNELS_LOADING = 'python (loading compiled)'
KERNELS_COMPILING = 'python (compiling)'
KERNELS_COMPILED = 'compiled'
KERNELS_FAILED = 'python (compile failed)'
KERNELS_UNCACHED = 'python (no kernel cache)'
KERNELS_PLAIN = 'python'


def _structure_of(params: MotorParams) -> MotorParams:
    try:
        return MotorParams(vanes=params.vanes, volume_model=params.volume_model,
                           fourier_harmonics=params.fourier_harmonics)
    except ParameterError:
        return params


def warm_up(params: MotorParams, config: NodeConfig) -> None:
    """Run every kernel the node's loop calls once, so that numba compiles them now.

    Does nothing when the physics runs as plain Python (nothing to compile).

    Parameters
    ----------
    params : MotorParams
        The node's model parameters.
    config : NodeConfig
        The node's loop settings.
    """
    if not COMPILED:
        return
    base = _structure_of(params)
    period_ns = config.physics_period_ns
    ticks = round(DRIVE_TIME / config.physics_period)
    for transition in VANE_TRANSITIONS:
        motor = base.replace(vane_transition=transition)
        runtime = MotorRuntime(motor, config)
        now = 0
        for direction in (1.0, -1.0):
            runtime.receive(Input.VALVE_A, direction * OPENING, now)
            runtime.receive(Input.VALVE_B, -direction * OPENING, now)
            for _ in range(ticks):
                runtime.tick(now)
                now += period_ns
        runtime.receive(Input.LOAD_TORQUE, -0.1, now)
        runtime.request(motor.replace(supply_pressure=0.9 * motor.supply_pressure), config)
        runtime.tick(now)
        runtime.diagnostics(now)
        runtime.plant.cell_pressures()          # motor_node's cell_pressures topic (cells)
        runtime.reset()
        simulated = MotorRuntime(motor, config.replace(publish_clock=True))
        simulated.receive(Input.VALVE_A, OPENING, 0)
        for _ in range(10):
            simulated.tick_simulated()


class BackgroundCompile:
    """Compile a node's kernels in a child process, load them in a thread, then call back.

    The caller has put the process on the plain variants (:func:`start_plain`; the
    cache lacked a kernel, :func:`warm_up_if_cached`) and goes live; :meth:`start` starts the child (:func:`warm_up` on the node's motor and
    settings). When it has finished, the signatures it compiled or loaded are loaded here
    (:func:`airmotor_sim.physics.jit.load_signatures`: from the cache it filled), and
    ``on_ready`` switches to them between two ticks.

    Parameters
    ----------
    params, config : MotorParams, NodeConfig
        What the node runs (validated), for the child's warm-up.
    on_compiling : callable
        Called (in the thread) when the child starts compiling, with the cache directory.
    on_ready : callable
        Called (in the thread) once the compiled variants are loaded here.
    on_failure : callable
        Called (in the thread) with a one-line reason if the plain variants stay in
        force: the child failed, or it had no cache to leave its kernels in (compiling
        them in this process instead would stall its loop for up to a second at a time,
        docs/performance.md).
    """

    def __init__(self, params: MotorParams, config: NodeConfig,
                 on_compiling: Callable[[str], None], on_ready: Callable[[], None],
                 on_failure: Callable[[str], None]) -> None:
        self._request = json.dumps({'params': params.as_dict(), 'config': config.as_dict()})
        self._on_compiling = on_compiling
        self._on_ready = on_ready
        self._on_failure = on_failure
        self._child: subprocess.Popen | None = None
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name='kernel_compile', daemon=True)
        #: Where the kernels are: one of the ``KERNELS_*`` texts.
        self.status = KERNELS_LOADING
        #: Wall time in s that loading the compiled kernels here took (once loaded).
        self.load_time: float | None = None

    def start(self) -> None:
        """Start the child and the thread that waits for it."""
        self._thread.start()

    def stop(self) -> None:
        """End the child if it still runs; nothing is called back after this."""
        self._stopping.set()
        child = self._child
        if child is not None and child.poll() is None:
            child.kill()

    def _run(self) -> None:
        try:
            signatures = self._compile_in_child()
            if signatures is None or self._stopping.is_set():
                return
            start = time.monotonic()
            jit.load_signatures(signatures)
            self.load_time = time.monotonic() - start
        except Exception as exc:             # a broken install, a full disk: stay plain
            if not self._stopping.is_set():
                self.status = KERNELS_FAILED
                self._on_failure(f'{type(exc).__name__}: {exc}')
            return
        if not self._stopping.is_set():
            self.status = KERNELS_COMPILED
            self._on_ready()

    def _compile_in_child(self) -> dict | None:
        """Run the child to its end; return its signatures (None: it failed, reported)."""
        # The child imports this very package, whatever the working directory holds.
        root = str(Path(airmotor_sim.__file__).resolve().parents[1])
        path = os.environ.get('PYTHONPATH')
        env = {**os.environ, 'PYTHONPATH': root + (os.pathsep + path if path else '')}
        with tempfile.TemporaryDirectory(prefix='airmotor_kernels_') as folder:
            report = Path(folder) / 'signatures.pickle'
            self._child = child = subprocess.Popen(
                [sys.executable, '-P', '-m', __name__, str(report)], stdin=subprocess.PIPE,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
            if self._stopping.is_set():      # stopped while it started
                child.kill()
            child.stdin.write(self._request)
            child.stdin.close()
            output = []
            for line in child.stdout:
                if line.startswith(COMPILING + ' '):
                    where = line[len(COMPILING) + 1:].strip()
                    if where == 'None':      # nowhere to leave them for this process
                        child.kill()
                        child.wait()
                        self.status = KERNELS_UNCACHED
                        self._on_failure('no writable directory for numba\'s kernel cache: '
                                         'set NUMBA_CACHE_DIR to one')
                        return None
                    self.status = KERNELS_COMPILING
                    self._on_compiling(where)
                else:
                    output.append(line.rstrip())
            if child.wait() != 0:
                if not self._stopping.is_set():
                    self.status = KERNELS_FAILED
                    last = next((line for line in reversed(output) if line), '')
                    self._on_failure(f'the compiling process ended with exit code '
                                     f'{child.returncode}: {last}')
                return None
            return pickle.loads(report.read_bytes())


def switch_to_compiled(runtime: MotorRuntime | None) -> None:
    """Put the process on the compiled kernels (loaded) between two ticks of ``runtime``.

    The state carries over as it is; the plant's integrator is made again, to call the
    compiled kernel's entry point (:func:`airmotor_sim.physics.jit.specialised`). Call
    it where no tick runs (the node holds its physics lock).

    Parameters
    ----------
    runtime : MotorRuntime or None
        The node's runtime (None: a managed node not configured, nothing to remake).
    """
    jit.use_compiled()
    if runtime is not None:
        plant = runtime.plant
        plant.configure(plant.params, plant.settings, runtime.command)


def start_plain() -> bool:
    """Put the process on the plain kernels if it has no compiled one yet.

    A node calls this first, then :func:`warm_up_if_cached` once it has its parameters:
    on a process that has not loaded a kernel, the parameters are validated on the plain
    ones; a process that already has them (a second node, a managed node configured
    again) warms up as before. numba's own start-up (its code generator's tables, half a
    second) is done now, before anything goes live: it holds the interpreter lock for
    long stretches.

    Returns
    -------
    bool
        True if the plain variants are now in force.
    """
    if not COMPILED:
        return False
    if not jit.compiled_in_force():
        return True                          # an earlier node's compilation has not ended
    if jit.loaded():
        return False
    jit.use_plain()
    jit.start_compiler()
    return True


def warm_up_if_cached(params: MotorParams, config: NodeConfig) -> bool:
    """:func:`warm_up` on the compiled kernels if numba's cache holds them all.

    A node on the plain kernels (:func:`start_plain`) calls this before it goes live.
    On a warm cache the compiled kernels are loaded now, before anything goes live, and
    stay in force: loading them beside a running loop would stall it (the loading holds
    the interpreter lock for tenths of a second). On a cold cache the warm-up stops at
    the first kernel it would compile, having compiled nothing, and the plain ones are put
    back in force: the node goes live on them and compiles with :class:`BackgroundCompile`.

    Parameters
    ----------
    params, config : MotorParams, NodeConfig
        What the node runs (validated).

    Returns
    -------
    bool
        True if the plain variants stay in force (the cache lacks a kernel).
    """
    jit.use_compiled()
    if jit.from_cache_only(partial(warm_up, params, config)):
        return False
    jit.use_plain()
    return True


def main(argv: Sequence[str] | None = None) -> int:
    """Be the child of :class:`BackgroundCompile` (module docstring); return the exit code."""
    # Background work: the node's loop and everything else on the machine come first.
    os.nice(NICENESS)
    report = Path((sys.argv[1:] if argv is None else argv)[0])
    request = json.loads(sys.stdin.read())
    params = MotorParams(**request['params'])
    config = NodeConfig(**request['config'])
    with jit.on_first_compile(lambda where: print(f'{COMPILING} {where}', flush=True)):
        warm_up(params, config)
    report.write_bytes(pickle.dumps(jit.signatures()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
