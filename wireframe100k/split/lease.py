"""Leases: a shard in flight says who builds it, so a second build neither sweeps nor restarts it.

``_shards/shard-NNNNNN.lease`` holds the builder's host, pid (and the pid's start time), the Slurm
job or Ray task id where there is one, the build's id and a heartbeat (Unix seconds) that a thread
refreshes every ``HEARTBEAT_S``. A lease is *live* while its heartbeat is younger than ``TTL_S``,
except that one on this host whose process is gone (or is another process under a reused pid) is
dead at once, so a build killed here is resumed without waiting. A build skips shards whose lease
is live and sweeps temporaries only of shards without one. The retry of the same job (same build
id, e.g. Ray re-running a task whose worker died) takes its own lease over.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import threading
import time
from dataclasses import dataclass

from ..errors import BuildError
from ..proc import process_start_ticks
from .shards import RECORDS_DIR, shard_name, shard_stem, write_atomic

HEARTBEAT_S = 30.0
TTL_S = 300.0  # ten heartbeats: a busy file system or a paused VM does not lose a lease


def lease_path(root: str, index: int) -> str:
    return f"{root}/{RECORDS_DIR}/{shard_stem(index)}.lease"


def _job_id() -> str | None:
    for var in ("SLURM_ARRAY_JOB_ID", "SLURM_JOB_ID"):
        if os.environ.get(var):
            task = os.environ.get("SLURM_ARRAY_TASK_ID")
            return f"slurm:{os.environ[var]}" + (f"_{task}" if task else "")
    ray = sys.modules.get("ray")  # only where Ray runs this process: importing it costs seconds
    if ray is not None:
        try:
            if ray.is_initialized():
                return f"ray:{ray.get_runtime_context().get_task_id()}"
        except Exception:  # not inside a task: no job id to record
            pass
    return None


def read_lease(fs, root: str, index: int) -> dict | None:
    try:
        with fs.open(lease_path(root, index), "rb") as f:
            return json.loads(f.read())
    except FileNotFoundError:
        return None
    except ValueError:  # a lease cut short by a crash of its writer: nobody holds it
        return None


def lease_is_live(lease: dict | None, now: float | None = None) -> bool:
    if lease is None:
        return False
    now = time.time() if now is None else now
    if now - float(lease.get("heartbeat", 0)) > TTL_S:
        return False
    if lease.get("host") == socket.gethostname():
        start = process_start_ticks(int(lease.get("pid", -1)))
        if start is None or (lease.get("pid_start") is not None and start != lease["pid_start"]):
            return False
    return True


def describe(lease: dict) -> str:
    job = f", {lease['job']}" if lease.get("job") else ""
    age = time.time() - float(lease.get("heartbeat", 0))
    return f"host {lease.get('host')}, pid {lease.get('pid')}{job}, heartbeat {age:.0f} s ago"


@dataclass
class Lease:
    """Hold shard ``index``'s lease while the ``with`` block runs (heartbeat in a thread)."""

    fs: object
    root: str
    index: int
    build_id: str

    def _write(self) -> None:
        body = {"shard": self.index, "build": self.build_id, "host": socket.gethostname(),
                "pid": os.getpid(), "pid_start": process_start_ticks(os.getpid()), "job": self._job,
                "started": self._started, "heartbeat": time.time()}
        write_atomic(self.fs, lease_path(self.root, self.index), json.dumps(body).encode())

    def __enter__(self) -> Lease:
        other = read_lease(self.fs, self.root, self.index)
        if lease_is_live(other) and other.get("build") != self.build_id:
            raise BuildError(f"{shard_name(self.index)} is being built by another build ({describe(other)})",
                             path=self.root)
        self._job, self._started = _job_id(), time.time()
        self._write()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name=f"lease-{self.index}", daemon=True)
        self._thread.start()
        return self

    def _beat(self) -> None:
        while not self._stop.wait(HEARTBEAT_S):
            try:
                self._write()
            except OSError:  # a missed beat is retried; TTL_S covers ten of them
                pass

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        try:
            self.fs.rm(lease_path(self.root, self.index))
        except FileNotFoundError:
            pass
