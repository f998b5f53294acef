"""Run one job as a worker process runs it, with huey's interrupt delivered where Python drops
it: ``python interrupted_render.py DATA_DIR JOB_ID`` prints what became of the job.

huey's SIGTERM handler in a worker process raises KeyboardInterrupt in the running task. Here
the signal comes as the render starts its encoder (a fork with a ``preexec_fn``), inside an
at-fork hook, as it came in CI ("Exception ignored in: <function _releaseLock>": logging's
hook); Python prints such an exception and goes on. The handler is huey's as it stands while
a task runs (a task is in flight, so it raises); everything else is the worker's own code.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path
from types import FrameType, SimpleNamespace

from service.settings import Settings
from service.worker import JobRunner


def _huey_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def main(data_dir: str, job_id: str) -> None:
    settings = Settings(data_dir=Path(data_dir), lease_seconds=30, heartbeat_seconds=0.2)
    runner = JobRunner(settings)
    signal.signal(signal.SIGTERM, _huey_interrupt)
    runner.latch_interrupts()  # the worker process's startup hook, after huey's handler
    forks: list[int] = []

    def interrupt_in_the_fork_hook() -> None:
        if not forks:
            forks.append(os.getpid())
            signal.raise_signal(signal.SIGTERM)  # the handler runs (and raises) right here

    os.register_at_fork(after_in_parent=interrupt_in_the_fork_hook)
    try:
        outcome = runner.run(job_id)
    except KeyboardInterrupt:
        # what huey does with a task it interrupted: SIGNAL_INTERRUPTED
        runner.on_interrupted("interrupted", SimpleNamespace(args=(job_id,)))
        outcome = "interrupted"
    print(outcome, len(forks))


if __name__ == "__main__":
    main(*sys.argv[1:])
