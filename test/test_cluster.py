"""RunPool (offline/cluster.py): the same results in order here, in local processes and
on a dask.distributed cluster whose scheduler and workers run as separate processes;
``sweep --scheduler`` writes the local run's rows."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

import pytest

from airmotor_sim.cli import main
from airmotor_sim.config_schema import ParameterError
from airmotor_sim.harness.processes import stop_process_group
from airmotor_sim.offline import cluster
from airmotor_sim.offline.batch import grid, run_batch, run_job
from airmotor_sim.offline.cluster import RunPool
from airmotor_sim.offline.simulate import SolverConfig, summarize
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

DASK = Path(sys.executable).parent / 'dask'
SOLVER = SolverConfig(sample_interval=0.01)
#: Wall time allowed for the scheduler to write its file and the workers to join, s.
START_TIMEOUT = 120.0


def _jobs() -> list:
    _, cases = grid(MotorParams(), ValveCommand(0.002, -0.002),
                    {'vanes': [4, 8], 'load_torque': [0.0, -0.3, -0.6]})
    return [(case, 0.2, SOLVER, summarize) for case in cases]


def test_local_processes_give_the_serial_results_in_order() -> None:
    jobs = _jobs()
    serial = [run_job(job) for job in jobs]
    seen = []
    with RunPool(workers=2) as pool:
        assert pool.map(run_job, jobs, lambda done, total: seen.append((done, total))) \
            == serial
        assert list(pool.imap(run_job, iter(jobs), chunk_size=4)) == serial
    assert seen == [(k, len(jobs)) for k in range(1, len(jobs) + 1)]
    with RunPool(workers=1) as pool:
        assert pool.map(run_job, jobs) == serial
        assert pool.where == 'this process'


def test_refuses_bad_worker_counts_and_an_unreachable_scheduler(
        monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ParameterError, match="'--workers' = 0"):
        RunPool(workers=0)
    with pytest.raises(ParameterError, match='cannot be given with --scheduler'):
        RunPool(workers=2, scheduler='tcp://127.0.0.1:1')
    monkeypatch.setattr(cluster, 'CONNECT_TIMEOUT', 1.0)
    with pytest.raises(ParameterError, match="'--scheduler' = 'tcp://127.0.0.1:1': no dask "
                                             'scheduler answered'):
        with RunPool(scheduler='tcp://127.0.0.1:1'):
            pass


def test_sweep_refuses_an_unreachable_scheduler_in_one_line(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setattr(cluster, 'CONNECT_TIMEOUT', 1.0)
    code = main(['sweep', '--duration', '0.1', '--vary', 'vanes=4,8', '--scheduler',
                 'tcp://127.0.0.1:1', '--output', str(tmp_path / 'sweep.csv')])
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1 and 'no dask scheduler answered' in err
    assert not (tmp_path / 'sweep.csv').exists()


def _start(arguments: list[str], directory: Path, name: str) -> subprocess.Popen:
    """A dask command in its own process group, its output to a file."""
    log = open(directory / f'{name}.log', 'w')
    return subprocess.Popen([str(DASK), *arguments], cwd=directory, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)


def _await(condition, what: str, processes: list[subprocess.Popen]) -> None:
    deadline = time.monotonic() + START_TIMEOUT
    while not condition():
        if any(p.poll() is not None for p in processes):
            raise RuntimeError(f'a dask process ended while waiting for {what}')
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {START_TIMEOUT:g} s waiting for {what}')
        time.sleep(0.05)


@pytest.fixture(scope='module')
def scheduler_file(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A dask scheduler and two one-thread workers, each a process of its own (started
    as a user starts them, in this test's environment: PYTHONPATH and
    AMENT_PREFIX_PATH of install/, so that they import the installed airmotor_sim);
    stopped afterwards."""
    from distributed import Client

    directory = tmp_path_factory.mktemp('dask')
    path = directory / 'scheduler.json'
    processes = [_start(['scheduler', '--port', '0', '--no-dashboard', '--scheduler-file',
                         str(path)], directory, 'scheduler')]
    try:
        _await(path.exists, 'the scheduler file', processes)
        for k in range(2):
            processes.append(_start(['worker', '--scheduler-file', str(path), '--nworkers',
                                     '1', '--nthreads', '1', '--no-dashboard'],
                                    directory, f'worker{k}'))
        with Client(scheduler_file=str(path), timeout=START_TIMEOUT) as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT)
        yield str(path)
    finally:
        for process in reversed(processes):
            stop_process_group(process)


def test_workers_import_the_installed_package(scheduler_file: str) -> None:
    from distributed import Client

    import airmotor_sim
    with Client(scheduler_file=scheduler_file) as client:
        paths = client.run(cluster._worker_package)
        environments = client.run(lambda: os.environ.get('PYTHONPATH'))
    assert len(paths) == 2
    assert set(paths.values()) == {str(Path(airmotor_sim.__file__).parent)}
    assert set(environments.values()) == {os.environ.get('PYTHONPATH')}


def test_a_cluster_gives_the_local_results_in_order(scheduler_file: str) -> None:
    jobs = _jobs()
    with RunPool(workers=2) as pool:
        local = pool.map(run_job, jobs)
    with RunPool(scheduler=scheduler_file) as pool:
        assert pool.slots == 2
        assert pool.map(run_job, jobs) == local
        assert list(pool.imap(run_job, iter(jobs), chunk_size=1)) == local
        _, cases = grid(MotorParams(), ValveCommand(0.002, -0.002), {'vanes': [4, 8]})
        assert run_batch(cases, 0.2, SOLVER, pool=pool) == run_batch(cases, 0.2, SOLVER)
    with open(scheduler_file) as file:
        address = __import__('json').load(file)['address']
    with RunPool(scheduler=address) as pool:
        assert pool.map(run_job, jobs[:2]) == local[:2]


def test_sweep_on_a_cluster_writes_the_rows_of_the_local_sweep(
        scheduler_file: str, tmp_path: Path) -> None:
    arguments = ['sweep', '--duration', '0.2', '--sample-interval', '0.01', '--valve-a',
                 '0.002', '--valve-b', '-0.002', '--vary', 'vanes=4,8',
                 '--vary', 'supply_pressure=400000,600000']
    assert main([*arguments, '--output', str(tmp_path / 'local.csv')]) == 0
    assert main([*arguments, '--scheduler', scheduler_file,
                 '--output', str(tmp_path / 'cluster.csv')]) == 0
    local = list(csv.reader(open(tmp_path / 'local.csv')))
    assert len(local) == 5
    assert list(csv.reader(open(tmp_path / 'cluster.csv'))) == local


def test_the_tuner_on_a_cluster_finds_the_local_result(scheduler_file: str) -> None:
    from airmotor_sim.control.speed_loop import ControllerConfig
    from airmotor_sim.driver.node_config import NodeConfig
    from airmotor_sim.evaluation.tuner import DDS_LOOPS, Plant, tune

    plant = Plant(MotorParams(), NodeConfig(), DDS_LOOPS[:1])
    start = ControllerConfig(kp=1e-6)
    with RunPool(workers=1) as pool:
        local = tune(plant, start, pool, budget=15)
    with RunPool(scheduler=scheduler_file) as pool:
        assert tune(plant, start, pool, budget=15) == local


def test_calibrate_on_a_cluster_writes_the_local_file(scheduler_file: str,
                                                      tmp_path: Path) -> None:
    from airmotor_sim.harness.processes import shipped_config

    sheet = str(shipped_config('datasheets') / 'small_0.2kW.yaml')
    assert main(['calibrate', sheet, '--output', str(tmp_path / 'local.yaml')]) == 0
    assert main(['calibrate', sheet, '--scheduler', scheduler_file,
                 '--output', str(tmp_path / 'cluster.yaml')]) == 0
    local = (tmp_path / 'local.yaml').read_text()
    assert 'sonic_conductance_a' in local
    assert (tmp_path / 'cluster.yaml').read_text() == local


def test_calibrate_from_a_recording_refuses_a_scheduler(tmp_path: Path, capsys) -> None:
    assert main(['calibrate', '--recording', str(tmp_path), '--scheduler', 'tcp://x:1',
                 '--output', str(tmp_path / 'motor.yaml')]) == 2
    assert "--scheduler" in capsys.readouterr().err
