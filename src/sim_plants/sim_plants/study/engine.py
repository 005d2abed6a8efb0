"""Running study tasks on Dask distributed: a LocalCluster of worker processes by default, or the workers of a
running scheduler (``dask scheduler`` + ``dask worker`` on other machines, docs/study.md).

Dask reschedules the tasks of a worker that dies on the remaining workers; each task is keyed by its id and
hash, and rows are taken once per task id, so a rerun task is never counted twice.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator

from ilc_core.study.spec import StudySpec
from ilc_core.study.tasks import Task
from sim_plants.study.run import build_setup, run_task

CONNECT_TIMEOUT = 5.0  # [s] to reach a scheduler before giving up


class EngineError(RuntimeError):
    """The engine could not run the study (no scheduler, a task failing on every worker); one line."""


def check_study(spec: StudySpec) -> None:
    """ValueError naming the plant, law or option when the study cannot run, before any worker starts."""
    try:
        setup = build_setup(spec.plant, spec.model_file, spec.truth_file)
    except KeyError as exc:
        raise ValueError(f"plant: {exc.args[0]}") from None
    for law, options in spec.laws:
        setup.check_law(law, options)


@contextlib.contextmanager
def engine(scheduler: str | None = None, workers: int = 2, timeout: float = CONNECT_TIMEOUT) -> Iterator:
    """A dask.distributed Client: of the scheduler at ``scheduler`` (tcp://host:port), or of a LocalCluster of
    ``workers`` single-threaded worker processes that ends with the block.

    Raises
    ------
    EngineError
        If no scheduler answers at ``scheduler`` within ``timeout`` seconds, or it has no worker by then.
    """
    from distributed import Client, LocalCluster

    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL)  # worker heartbeat noise under load
        with cluster, Client(cluster) as client:
            yield client
        return
    try:
        client = Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise EngineError(f"no Dask scheduler answers at {scheduler} within {timeout:g} s ({reason})") from None
    with client:
        try:
            client.wait_for_workers(1, timeout=timeout)
        except TimeoutError:
            raise EngineError(f"the Dask scheduler at {scheduler} has no workers (none joined within "
                              f"{timeout:g} s; start some with: dask worker {scheduler})") from None
        yield client


def run_tasks(client, tasks: list[Task], on_row: Callable[[dict], None]) -> dict[str, dict]:
    """Run ``tasks`` on the client's workers; call ``on_row(row)`` once per task as it finishes.

    Returns the rows by task id. Raises EngineError when a task raises on a worker or is lost with its workers
    more often than the scheduler allows (``distributed.scheduler.allowed-failures``); the remaining tasks are
    cancelled and the rows finished so far have been passed to ``on_row``.
    """
    from distributed import as_completed

    if not tasks:
        return {}
    futures = client.map(run_task, tasks, key=[f"ilc-study-{t.task_id}-{t.task_hash}" for t in tasks])
    by_key = {f.key: t for f, t in zip(futures, tasks)}
    rows: dict[str, dict] = {}
    try:
        for future in as_completed(futures):
            task = by_key[future.key]
            try:
                row = future.result()
            except Exception as exc:  # the task's own exception or KilledWorker, re-raised by Dask
                raise EngineError(f"task {task.task_id} failed: {type(exc).__name__}: {exc}") from None
            if row["task_id"] not in rows:  # a task id is counted once
                rows[row["task_id"]] = row
                on_row(row)
    finally:
        client.cancel([f for f in futures if not f.done()])
    return rows
