"""Installed executables as processes: where they are, starting and stopping them.

The package's console scripts run as the user runs them (``ros2 run``): each in its own
process group, output to a file, stopped with a signal and killed after a grace time.
Used by the demo, the benchmarks and the tests. No rclpy here: a process needs none.
"""

from __future__ import annotations

import os
import signal
import subprocess
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Mapping, Sequence

from ament_index_python.packages import get_package_prefix

from airmotor_sim.config_schema import shipped_config

PACKAGE = 'airmotor_sim'


def installed_executable(name: str) -> Path:
    """Return a console script of the package where ``ros2 run`` looks for it."""
    return Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE / name


def stop_process_group(process: subprocess.Popen, sig: int = signal.SIGINT,
                       timeout: float = 10.0) -> tuple[int, str | None, str | None]:
    """Send ``sig`` to a process's group, wait, and kill the group after ``timeout`` s.

    Parameters
    ----------
    process : subprocess.Popen
        A process started with ``start_new_session=True``.
    sig : int
        The signal to stop it with (SIGINT, as Ctrl-C; SIGTERM; ...).
    timeout : float
        Seconds to wait before SIGKILL.

    Returns
    -------
    tuple
        Exit code (-SIGKILL if it had to be killed), and stdout and stderr where they
        were pipes (else None). Stopping a process that has ended is harmless.
    """
    if process.poll() is None:
        os.killpg(process.pid, sig)
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        out, err = process.communicate()
    return process.returncode, out, err


class NodeProcess:
    """An installed node executable running in its own process group, output to a file.

    Parameters
    ----------
    executable : str
        Name of the console script (``motor_node``, ``speed_controller``, ``record``).
    ros_args : sequence of str
        Arguments after ``--ros-args``.
    args : sequence of str
        The executable's own arguments, before ``--ros-args`` (``record -o DIR``).
    env : mapping of str to str, optional
        Environment variables to set for it, over this process's environment.
    prefix : sequence of str
        A command that runs the executable (``prlimit --rtprio=0``).
    """

    def __init__(self, executable: str, ros_args: Sequence[str] = (),
                 args: Sequence[str] = (), env: Mapping[str, str] | None = None,
                 prefix: Sequence[str] = ()) -> None:
        self.name = executable
        self._log = tempfile.TemporaryFile(mode='w+')
        self._output: str | None = None
        self.process = subprocess.Popen(
            [*prefix, str(installed_executable(executable)), *args, '--ros-args', *ros_args],
            stdout=self._log, stderr=subprocess.STDOUT, text=True, start_new_session=True,
            env={**os.environ, **env} if env else None)

    def output_so_far(self) -> str:
        """Return what the running process has printed so far (all of it once stopped).

        Read without moving the file's offset, which the process shares to write.
        """
        if self._output is not None:
            return self._output
        descriptor = self._log.fileno()
        return os.pread(descriptor, os.fstat(descriptor).st_size, 0).decode(errors='replace')

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> tuple[int, str]:
        """Send ``sig`` to the process group, wait (kill after ``timeout`` s).

        Returns
        -------
        tuple
            The exit code and everything the process printed (stopping twice is
            harmless).
        """
        stop_process_group(self.process, sig, timeout)
        if self._output is None:
            self._log.seek(0)
            self._output = self._log.read()
            self._log.close()
        return self.process.returncode, self._output


@contextmanager
def stopped_afterwards(processes: list[NodeProcess]) -> Iterator[dict[str, str]]:
    """Stop every process in ``processes`` after the block, checking how each ended.

    The list is read when the block ends, so processes started in it count too.

    Yields
    ------
    dict of str to str
        Filled after the block: what each process printed, by name.

    Raises
    ------
    RuntimeError
        For a TimeoutError in the block, or a process that does not stop with exit code
        0, with what the processes printed.
    """
    outputs: dict[str, str] = {}
    try:
        yield outputs
    except TimeoutError as exc:
        printed = [f'--- {p.name} ---\n{p.stop()[1]}' for p in processes]
        raise RuntimeError(f'{exc}\n' + '\n'.join(printed)) from None
    finally:
        stopped = [(p.name, *p.stop()) for p in processes]
    for name, code, output in stopped:
        if code != 0:
            raise RuntimeError(f'{name} stopped with exit code {code}:\n{output}')
        outputs[name] = output


def start_loop(motor_args: Sequence[str] = (), controller_args: Sequence[str] = ()
               ) -> tuple[NodeProcess, NodeProcess]:
    """Start motor_node and speed_controller with the shipped params files.

    Parameters
    ----------
    motor_args, controller_args : sequence of str
        Further ROS arguments of each (``-p name:=value``), after the params file.

    Returns
    -------
    tuple of NodeProcess
        The motor and the controller.
    """
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config('motor.yaml')),
                                       *motor_args])
    controller = NodeProcess('speed_controller',
                             ['--params-file', str(shipped_config('speed_controller.yaml')),
                              *controller_args])
    return motor, controller
