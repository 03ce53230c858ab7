"""Where shard jobs run: a local process pool, a Ray cluster, or Slurm through submitit.

Every executor takes a list of ``ShardJob`` and yields ``(job, record_or_exception)`` as jobs end,
in completion order; the builder turns them into the manifest. A job's own models never raise
(their failures are in the record); an exception here means the job itself died (a killed worker,
a node lost) after the executor's retries.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import queue
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

from ..errors import BuildError
from ..proc import die_with_parent
from .shard_job import ShardJob, run_shard_job

log = logging.getLogger(__name__)

Progress = Callable[[str, int, bool], None]


def threads_per_worker(workers: int, requested: int = 0) -> int:
    """Threads for each render worker: as requested, else the machine's cores split evenly."""
    if requested > 0:
        return requested
    return max(1, (os.cpu_count() or 1) // max(1, workers))


# --- local -------------------------------------------------------------------------------------

def _local_job(task, job, events) -> dict:
    return task(job, progress=lambda m, v, failed: events.put((m, v, failed)))


@dataclass
class LocalExecutor:
    """A pool of ``workers`` processes, each building one shard at a time."""

    workers: int = 1
    task: Callable = run_shard_job  # job, progress -> record; the survey runs its own

    def run(self, jobs: list[ShardJob], progress: Progress) -> Iterator[tuple[ShardJob, object]]:
        ctx = mp.get_context("spawn")
        with ctx.Manager() as manager:
            events = manager.Queue()
            with ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                     initializer=die_with_parent) as pool:
                pending = {pool.submit(_local_job, self.task, job, events): job for job in jobs}
                while pending:
                    done, _ = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                    _drain(events, progress)
                    for fut in done:
                        job = pending.pop(fut)
                        try:
                            yield job, fut.result()
                        except Exception as e:  # the job's process died
                            yield job, e
                _drain(events, progress)


def _drain(events, progress: Progress) -> None:
    while True:
        try:
            progress(*events.get_nowait())
        except queue.Empty:
            return


# --- Ray ---------------------------------------------------------------------------------------

@dataclass
class RayExecutor:
    """Each shard a Ray task needing ``threads`` CPUs (and ``gpus`` GPUs), retried on worker death.

    Joins the cluster at ``address`` ("auto" for the running one), or starts a local one of
    ``workers * threads`` CPUs.
    """

    address: str | None = None
    workers: int = 1
    threads: int = 1
    gpus: float = 0.0
    retries: int = 3
    task: Callable = run_shard_job

    def run(self, jobs: list[ShardJob], progress: Progress) -> Iterator[tuple[ShardJob, object]]:
        try:
            import ray
        except ImportError:
            raise BuildError("--executor ray needs the 'ray' package (pip install 'ray[default]')") from None
        started_here = not ray.is_initialized()
        if started_here:
            if self.address:
                ray.init(address=self.address, log_to_driver=False)
            else:
                ray.init(num_cpus=self.workers * self.threads, num_gpus=0 if not self.gpus else None,
                         include_dashboard=False, log_to_driver=False)
        try:
            task = ray.remote(num_cpus=self.threads, num_gpus=self.gpus, max_retries=self.retries,
                              retry_exceptions=False)(self.task)
            refs = {task.remote(job): job for job in jobs}
            while refs:
                done, _ = ray.wait(list(refs), num_returns=1)
                for ref in done:
                    job = refs.pop(ref)
                    try:
                        record = ray.get(ref)
                    except Exception as e:
                        yield job, e
                        continue
                    _report_record(record, progress)
                    yield job, record
        finally:
            if started_here:
                ray.shutdown()


def _report_record(record: dict, progress: Progress) -> None:
    for model_id, m in record["models"].items():
        progress(model_id, m["views"], False)
    for f in record["failures"]:
        progress(f["model_id"], 0, True)


# --- Slurm (submitit) ----------------------------------------------------------------------------

@dataclass
class SlurmExecutor:
    """A submitit job array, one shard per task, resubmitted up to ``retries`` times on failure.

    ``cluster=None`` lets submitit pick Slurm when present; "local" runs the array as local
    processes (used by the tests), "debug" in this process.
    """

    folder: str
    partition: str | None = None
    timeout_min: int = 240
    cpus: int = 4
    gpus: int = 0
    retries: int = 2
    parallelism: int = 256
    cluster: str | None = None
    poll_seconds: float = 2.0
    task: Callable = run_shard_job

    def _executor(self):
        try:
            import submitit
        except ImportError:
            raise BuildError("--executor slurm needs the 'submitit' package") from None
        ex = submitit.AutoExecutor(folder=self.folder, cluster=self.cluster)
        params = dict(timeout_min=self.timeout_min, cpus_per_task=self.cpus,
                      slurm_array_parallelism=self.parallelism, name="wireframe100k")
        if self.gpus:
            params["gpus_per_node"] = self.gpus
        if self.partition:
            params["slurm_partition"] = self.partition
        ex.update_parameters(**params)
        return ex

    def run(self, jobs: list[ShardJob], progress: Progress) -> Iterator[tuple[ShardJob, object]]:
        Path(self.folder).mkdir(parents=True, exist_ok=True)
        ex = self._executor()
        attempts = {job.index: 0 for job in jobs}
        running = dict(zip(ex.map_array(self.task, jobs), jobs))
        while running:
            time.sleep(self.poll_seconds)
            for sjob in [j for j in running if j.done()]:
                job = running.pop(sjob)
                try:
                    record = sjob.result()
                except Exception as e:
                    attempts[job.index] += 1
                    if attempts[job.index] <= self.retries:
                        log.warning("shard %d failed on Slurm (%s); resubmitting (%d/%d)",
                                    job.index, type(e).__name__, attempts[job.index], self.retries)
                        running[ex.submit(self.task, job)] = job
                    else:
                        yield job, e
                    continue
                _report_record(record, progress)
                yield job, record
