"""Which physics kernels motor_node runs, and the switch from the plain to the compiled.

A motor_node that has its process to itself loads the compiled kernels before it goes
live where numba's cache holds them; on a cold cache it goes live at once on the
plain-Python variants of the kernels, while a child process compiles them
(:class:`~airmotor_sim.driver.warmup.BackgroundCompile`); when they are loaded,
:class:`KernelSwitch` has the physics thread switch to them between two ticks
(:meth:`~airmotor_sim.ros.physics_thread.PhysicsThread.switch_kernels`). A node built
among other work warms up on the compiled kernels before it goes live instead. This
module is the ROS side of that: the log lines and the diagnostics' ``kernels`` value.
"""

from __future__ import annotations

import gc
from functools import partial

from rclpy.impl.rcutils_logger import RcutilsLogger

from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.driver.warmup import (
    KERNELS_COMPILED,
    KERNELS_PLAIN,
    BackgroundCompile,
    warm_up,
    warm_up_if_cached,
)
from airmotor_sim.physics.jit import compiled_in_force, on_first_compile
from airmotor_sim.ros.physics_thread import PhysicsThread


class KernelSwitch:
    """The kernels of one node: compiled beside its loop, then switched to.

    Parameters
    ----------
    logger : RcutilsLogger
        The node's logger.
    physics : PhysicsThread
        The loop that switches between two ticks.
    """

    def __init__(self, logger: RcutilsLogger, physics: PhysicsThread) -> None:
        self._logger = logger
        self._physics = physics
        self._compile: BackgroundCompile | None = None

    def warm_up(self, parameters: MotorNodeParameters, plain: bool) -> bool:
        """Make the kernels of ``parameters`` ready before the node goes live.

        Parameters
        ----------
        parameters : MotorNodeParameters
            What the node runs.
        plain : bool
            Whether the process is on the plain kernels (:func:`start_plain
            <airmotor_sim.driver.warmup.start_plain>`): then the compiled ones are loaded
            if numba's cache holds them all (:func:`warm_up_if_cached
            <airmotor_sim.driver.warmup.warm_up_if_cached>`), else the plain ones stay in
            force. Otherwise they are compiled or loaded now, the compile logged.

        Returns
        -------
        bool
            True if the plain kernels stay in force: call :meth:`compile_beside` once
            the node is live.
        """
        params, config = parameters.params, parameters.config
        if plain:
            return warm_up_if_cached(params, config)
        with on_first_compile(self.log_compiling):
            warm_up(params, config)
        return False

    def compile_beside(self, parameters: MotorNodeParameters) -> None:
        """Compile the kernels in a child process while the loop runs the plain ones.

        Parameters
        ----------
        parameters : MotorNodeParameters
            What the node runs, for the child's warm-up.
        """
        self._compile = BackgroundCompile(parameters.params, parameters.config,
                                          partial(self.log_compiling, beside=True),
                                          self._on_ready, self._on_staying_plain)
        self._compile.start()
        self._logger.info('kernels: python until the compiled ones are loaded '
                          '(a background process compiles or loads them)')

    def log_compiling(self, cache_directory: str | None, beside: bool = False) -> None:
        """Log that the kernels compile (``on_first_compile``'s callback, or the child's)."""
        when = (f'first start only (cached in {cache_directory})' if cache_directory else
                'at every start (no writable cache directory: set NUMBA_CACHE_DIR)')
        meanwhile = '; the plain-Python ones run meanwhile' if beside else ''
        self._logger.info(f'compiling the physics kernels, {when}; this takes several '
                          f'seconds{meanwhile}')

    def _on_ready(self) -> None:
        # What loading the kernels built lives as long as the node: out of the garbage
        # collector's scans, as what start-up built (ros/support.py).
        gc.freeze()
        last_tick_ns = self._physics.switch_kernels()
        self._logger.info(f'kernels: compiled from now on (loaded in '
                          f'{self._compile.load_time:.3f} s, switched between two ticks'
                          + (f', after the tick at {last_tick_ns} ns)'
                             if last_tick_ns is not None else ')'))

    def _on_staying_plain(self, reason: str) -> None:
        self._logger.warning(f'kernels: the plain-Python ones stay in force: {reason}')

    def status(self) -> str:
        """Which kernels run, for the diagnostics."""
        if self._compile is not None:
            return self._compile.status
        return KERNELS_COMPILED if compiled_in_force() else KERNELS_PLAIN

    def stop(self) -> None:
        """Stop a compilation under way (the node is going down)."""
        if self._compile is not None:
            self._compile.stop()
