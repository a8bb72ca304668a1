"""Where many independent runs are computed: here, in a local process pool, or on a
dask.distributed cluster.

Sweeps, calibration and the controller tuner all map one plain function over many
items (a motor, a parameter set, a controller setting) and need the results in the
order of the items, whatever ran them, so that a run on a cluster gives the result of
the local run. :class:`RunPool` is that one abstraction: :meth:`RunPool.map` (a list)
and :meth:`RunPool.imap` (the results in order as they come, with a bounded number of
items in flight, so that a sweep of 100 000 motors writes its rows as they arrive
instead of holding them). It is built from the command line's ``--workers`` and
``--scheduler`` (:meth:`RunPool.from_options`) and used as a context manager.

- One worker (or one item): the items are run here, one after the other; nothing is
  pickled.
- Several workers: a :class:`concurrent.futures.ProcessPoolExecutor` (processes rather
  than threads: the closed-loop runs of the tuner are Python, which threads would
  serialise on the GIL).
- ``--scheduler ADDRESS`` (``tcp://host:port``, or the path of a scheduler file that
  ``dask scheduler --scheduler-file`` wrote): a :class:`distributed.Client`; the items
  go in chunks (a few per worker thread, at most :data:`MAX_CHUNK` items each), so that
  the scheduler handles thousands of tasks rather than one per item, and a bounded
  number of them is in flight at a time. Every worker must import ``airmotor_sim``
  (the same version): the function is sent by reference, as its module and name, and
  its arguments as pickles; :meth:`RunPool.__enter__` checks it, and waits a while for
  a first worker.

The function and the items must be picklable (a module-level function, dataclasses of
numbers), and the function deterministic: then every way of running gives the same
results, bit for bit.
"""

from __future__ import annotations

import itertools
import math
import os
from collections import deque
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence, TypeVar

from airmotor_sim.config_schema import ParameterError

T = TypeVar('T')
R = TypeVar('R')

#: Chunks in flight per worker slot (process or worker thread): enough to keep every
#: slot busy while results travel back, few enough that memory stays flat.
CHUNKS_IN_FLIGHT = 4
#: Most items in a chunk of :meth:`RunPool.map`: a chunk is one task (a few hundred of
#: them are cheap for a scheduler), and what is in flight stays a few thousand items.
MAX_CHUNK = 64
#: How long :meth:`RunPool.__enter__` waits for the scheduler to answer, and then for a
#: first worker to join it, s.
CONNECT_TIMEOUT = 30.0
WORKER_TIMEOUT = 60.0


def _apply(function: Callable[[T], R], chunk: Sequence[T]) -> list[R]:
    """Run ``function`` on each item of a chunk (the task a worker is given)."""
    return [function(item) for item in chunk]


def _worker_package() -> str:
    """Where a worker imports airmotor_sim from (run on each worker by the check)."""
    import airmotor_sim
    return str(Path(airmotor_sim.__file__).parent)


class RunPool:
    """Map a function over items, here, in local processes or on a dask cluster.

    Parameters
    ----------
    workers : int, optional
        Local worker processes (default: the number of CPUs; 1: in this process).
        Not with ``scheduler``: the cluster's workers are started with ``dask worker``.
    scheduler : str, optional
        Address of a dask.distributed scheduler (``tcp://host:port``) or the path of
        its scheduler file.

    Raises
    ------
    ParameterError
        For a number of workers below 1, or workers given with a scheduler.
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None) -> None:
        if workers is not None and workers < 1:
            raise ParameterError('--workers', workers, 'must be at least 1')
        if workers is not None and scheduler:
            raise ParameterError('--workers', workers, 'cannot be given with --scheduler: '
                                 'the cluster runs the workers `dask worker` started')
        self.workers = workers or (1 if scheduler else os.cpu_count() or 1)
        self.scheduler = scheduler or None
        self._executor: Executor | None = None
        self._client: Any = None

    @classmethod
    def from_options(cls, options: Any) -> RunPool:
        """Build the pool from parsed command-line options ``workers`` and
        ``scheduler`` (either may be missing: the local default)."""
        return cls(getattr(options, 'workers', None), getattr(options, 'scheduler', None))

    @property
    def where(self) -> str:
        """What runs the items, for progress lines and reports."""
        if self.scheduler:
            return f'dask cluster at {self.scheduler} ({self.slots} worker threads)'
        return 'this process' if self.workers == 1 else f'{self.workers} local processes'

    @property
    def slots(self) -> int:
        """How many items can run at once (a cluster's worker threads, once connected)."""
        if self._client is not None:
            return max(1, sum(self._client.nthreads().values()))
        return self.workers

    # The context -----------------------------------------------------------------

    def __enter__(self) -> RunPool:
        if self.scheduler:
            self._connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the local processes or disconnect from the cluster (its workers stay)."""
        if self._executor is not None:
            self._executor.shutdown(cancel_futures=True)
            self._executor = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def _connect(self) -> None:
        from distributed import Client
        address = self.scheduler
        is_file = Path(address).is_file()
        try:
            client = (Client(scheduler_file=address, timeout=CONNECT_TIMEOUT) if is_file
                      else Client(address, timeout=CONNECT_TIMEOUT))
        except (OSError, ValueError, TypeError) as exc:
            raise ParameterError('--scheduler', address, 'no dask scheduler answered there: '
                                 f'{exc}') from None
        self._client = client
        try:
            client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
            failed = {worker: path for worker, path in client.run(
                _worker_package, on_error='return').items() if not isinstance(path, str)}
        except (OSError, TimeoutError) as exc:
            self.close()
            raise ParameterError('--scheduler', address, f'no dask worker joined it within '
                                 f'{WORKER_TIMEOUT:g} s ({exc})') from None
        if failed:
            self.close()
            worker, error = next(iter(failed.items()))
            raise ParameterError('--scheduler', address, f'{len(failed)} worker(s) cannot '
                                 f'import airmotor_sim (as {worker}: {error}); start '
                                 '`dask worker` in the environment of the package')

    # Mapping ---------------------------------------------------------------------

    def map(self, function: Callable[[T], R], items: Iterable[T],
            progress: Callable[[int, int], None] | None = None) -> list[R]:
        """Return ``[function(item) for item in items]``, computed by the pool.

        Parameters
        ----------
        function : callable
            A picklable (module-level) function of one item.
        items : iterable
            Its arguments, picklable.
        progress : callable, optional
            Called here as ``progress(done, total)`` as results come in.

        Returns
        -------
        list
            The results, in the order of the items.
        """
        items = list(items)
        results = []
        for result in self.imap(function, items, self._chunk_size(len(items))):
            results.append(result)
            if progress is not None:
                progress(len(results), len(items))
        return results

    def imap(self, function: Callable[[T], R], items: Iterable[T],
             chunk_size: int = 1) -> Iterator[R]:
        """Yield ``function(item)`` for each item, in order, as the pool computes them.

        Items are taken from ``items`` as needed: at most :data:`CHUNKS_IN_FLIGHT`
        chunks per slot are in flight, so neither the items nor the results pile up.

        Parameters
        ----------
        function : callable
            A picklable (module-level) function of one item.
        items : iterable
            Its arguments, picklable; may be a generator.
        chunk_size : int
            Items per task (a chunk is one task of the executor or the cluster).
        """
        if chunk_size < 1:
            raise ValueError(f'chunk_size = {chunk_size}: must be at least 1')
        if self._client is None and self.workers == 1:
            yield from map(function, items)
            return
        submit = self._submitter()
        chunks = iter(lambda it=iter(items): list(itertools.islice(it, chunk_size)), [])
        pending: deque[Future] = deque()
        window = CHUNKS_IN_FLIGHT * self.slots
        try:
            for chunk in itertools.islice(chunks, window):
                pending.append(submit(_apply, function, chunk))
            while pending:
                done = pending.popleft().result()
                for chunk in itertools.islice(chunks, 1):
                    pending.append(submit(_apply, function, chunk))
                yield from done
        finally:
            for future in pending:
                future.cancel()

    def _submitter(self) -> Callable[..., Any]:
        if self._client is not None:
            client = self._client
            # pure=False: equal chunks (two equal motors) are still separate tasks.
            return lambda *args: client.submit(*args, pure=False)
        if self._executor is None:
            self._executor = ProcessPoolExecutor(max_workers=self.workers)
        return self._executor.submit

    def _chunk_size(self, count: int) -> int:
        """Items per task for ``count`` items: every slot gets CHUNKS_IN_FLIGHT chunks, of
        at most MAX_CHUNK items."""
        return min(MAX_CHUNK, max(1, math.ceil(count / (CHUNKS_IN_FLIGHT * self.slots))))
