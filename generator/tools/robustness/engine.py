"""Where the runs execute: `dask.distributed`, on a `LocalCluster` of this machine (one single-threaded
worker process per core by default: nothing to start) or on an existing cluster (`--scheduler
tcp://host:8786`).

The job is sent to the workers once (`Client.scatter`, broadcast); each task is one batch of runs
(`runs.run_batch`), which compiles the loop's C on its worker the first time (cached by its sha256).
Results come back in the order of the runs whatever finished first, so the figures are those of a
single process.
"""

from __future__ import annotations

import logging
import os
import re
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass

from ...errors import UserError
from .job import Job, Run
from .runs import Outcome, run_batch

CONNECT_TIMEOUT = 5.0  # seconds a --scheduler has to answer


@dataclass(frozen=True)
class Engine:
    """Where a study ran: "local" or "cluster", its workers, the wall time of the runs, runs per second."""

    kind: str
    workers: int
    wall_s: float = 0.0
    runs_per_s: float = 0.0

    def as_dict(self) -> dict:
        return {"kind": self.kind, "workers": self.workers, "wall_s": round(self.wall_s, 3),
                "runs_per_s": round(self.runs_per_s, 3)}


SHUTDOWN_LOGGERS = ("distributed", "tornado", "asyncio")


@contextmanager
def _quiet_shutdown():
    """A `mute()` that puts this process's Dask, tornado and asyncio loggers at CRITICAL, called when the runs are
    done (or failed) and before the cluster closes, and their levels restored after it closed: a worker's
    heartbeat racing the close logs a CommClosedError traceback, at exit 0, about nothing that went wrong (the
    runs' own failures come back through their futures)."""
    loggers = [logging.getLogger(name) for name in SHUTDOWN_LOGGERS]
    levels = [logger.level for logger in loggers]

    def mute() -> None:
        for logger in loggers:
            logger.setLevel(logging.CRITICAL)
    try:
        yield mute
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


@contextmanager
def client(scheduler: str | None, workers: int | None):
    """A Dask client: of a LocalCluster of `workers` processes (default: one per core), or connected to
    `scheduler`; refused (UserError) when the scheduler does not answer within CONNECT_TIMEOUT."""
    import distributed

    if scheduler is None:
        count = workers or os.cpu_count() or 1
        with _quiet_shutdown() as mute, distributed.LocalCluster(
                n_workers=count, threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.ERROR) as cluster, distributed.Client(cluster) as local:
            try:
                yield local, Engine("local", count)
            finally:
                mute()
        return
    remote = _connected(scheduler)
    with remote:
        count = len(remote.scheduler_info(n_workers=-1).get("workers", {}))
        if workers is not None and count < workers:
            remote.wait_for_workers(workers, timeout=CONNECT_TIMEOUT * 6)
            count = len(remote.scheduler_info(n_workers=-1).get("workers", {}))
        if count == 0:
            raise UserError(f"option --scheduler: the scheduler at {scheduler!r} has no workers",
                            hint="Start workers with `dask worker ADDRESS`.")
        yield remote, Engine("cluster", count)


def _connected(scheduler: str):
    """A Client of the scheduler at `scheduler` (tcp://host:port), or a UserError within CONNECT_TIMEOUT
    (and a few seconds): the handshake runs on a thread of its own, so a listener that is no Dask
    scheduler (one that accepts and never answers, an HTTP server) cannot hold the command."""
    import distributed

    address = scheduler if "://" in scheduler else f"tcp://{scheduler}"
    shown = scheduler[:80]
    if not re.fullmatch(r"tcp://[A-Za-z0-9._\-\[\]:]+:[0-9]{1,5}", address):
        raise UserError(f"option --scheduler: {shown!r} is not tcp://HOST:PORT", hint="The scheduler's address as "
                        "`dask scheduler` prints it, e.g. tcp://10.0.0.2:8786.")
    outcome: dict = {}

    def connect() -> None:
        try:
            outcome["client"] = distributed.Client(address, timeout=CONNECT_TIMEOUT)
        except Exception as exc:  # noqa: BLE001 - whatever the handshake raised is the message below
            outcome["error"] = " ".join(str(exc).split())[:160]
    thread = threading.Thread(target=connect, name="vsagen-dask-connect", daemon=True)
    thread.start()
    thread.join(CONNECT_TIMEOUT + 1.0)
    if "client" in outcome:
        return outcome["client"]
    raise UserError(f"option --scheduler: no Dask scheduler answered at {shown!r} within {CONNECT_TIMEOUT:g} s"
                    + (f" ({outcome['error']})" if "error" in outcome else ""),
                    hint="Start one with `dask scheduler` and workers with `dask worker ADDRESS`, or leave "
                         "out --scheduler for a cluster of this machine.")


def batches(runs: list[Run], size: int) -> list[list[Run]]:
    return [runs[k:k + size] for k in range(0, len(runs), size)]


def execute(dask_client, engine: Engine, job: Job, runs: list[Run], batch: int,
            progress=None) -> tuple[list[Outcome], Engine]:
    """Every run's outcome, in the order of `runs`, and the engine with its wall time; `progress(k)`
    after each batch that came back (k runs done)."""
    import distributed

    started = time.perf_counter()
    shared = dask_client.scatter(job, broadcast=True)
    parts = batches(runs, batch)
    futures = dask_client.map(run_batch, [shared] * len(parts), parts, pure=False)
    where = {future.key: k for k, future in enumerate(futures)}
    results: list[list[Outcome] | None] = [None] * len(parts)
    done = 0
    for future in distributed.as_completed(futures):
        results[where[future.key]] = future.result()
        done += len(parts[where[future.key]])
        if progress is not None:
            progress(done)
    wall = time.perf_counter() - started
    outcomes = [o for part in results for o in part]
    return outcomes, Engine(engine.kind, engine.workers, wall, len(runs) / wall if wall > 0 else 0.0)
