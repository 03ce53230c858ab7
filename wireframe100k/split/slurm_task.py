"""A shard job as a submitit ``Checkpointable``: requeued on time-out and preemption.

When Slurm signals a task (``signal_delay_s`` before its time limit, or on preemption), submitit
calls ``checkpoint`` and requeues the same call; the finished models of the shard are already
checkpointed (``checkpoint.ModelCheckpoints``), so the requeued task resumes at its first
unfinished model. Transient storage and network errors are retried here, ``retries`` times.
"""

from __future__ import annotations

import logging

import submitit

from .executors import is_transient
from .shard_job import ShardJob, run_shard_job

log = logging.getLogger(__name__)


class ShardTask(submitit.helpers.Checkpointable):
    """``ShardTask(retries)(job)`` builds shard ``job`` and returns its record."""

    def __init__(self, retries: int = 2):
        self.retries = retries

    def __call__(self, job: ShardJob) -> dict:
        attempt = 0
        while True:
            try:
                return run_shard_job(job)
            except Exception as e:
                attempt += 1
                if attempt > self.retries or not is_transient(e):
                    raise
                log.warning("shard %d: transient %s (%s); retrying (%d/%d)", job.index, type(e).__name__, e,
                            attempt, self.retries)

    def checkpoint(self, job: ShardJob) -> submitit.helpers.DelayedSubmission:
        """Requeue the same shard: it resumes from its model checkpoints."""
        log.warning("shard %d: time-out or preemption; requeued to resume from its checkpoints", job.index)
        return submitit.helpers.DelayedSubmission(self, job)
