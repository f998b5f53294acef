"""Tests marked ``exclusive`` run while no other test does, also when pytest-xdist runs the
suite in parallel processes (``scripts/test.sh``).

Such a test asserts a time bound of the product (a shutdown within its deadline, an outage
said within 5 s): the bound is the product's, on a machine that is not also running two
other tests of the suite. Every test holds a shared lock on a file of the run while it runs
(set-up and teardown included); an exclusive one holds it exclusively, so it starts once the
tests running elsewhere have ended, and none starts before it ends. A second lock taken first
by both (a turnstile) keeps the exclusive one from waiting forever behind tests that keep
overlapping. Without xdist (one process) nothing is locked.

A pytest plugin (``pytest_plugins`` in ``tests/conftest.py``).
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest


def _lock_files(config: pytest.Config) -> tuple[Path, Path] | None:
    """The run's two lock files, shared by its worker processes (None outside xdist)."""
    workerinput = getattr(config, "workerinput", None)
    if workerinput is None:
        return None
    # xdist gives each worker process a base temporary folder in the run's own folder.
    factory = getattr(config, "_tmp_path_factory", None)
    root = factory.getbasetemp().parent if factory is not None else Path(tempfile.gettempdir())
    name = f"exclusive-{workerinput['testrunuid']}"
    return root / f"{name}-turnstile.lock", root / f"{name}-running.lock"


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    files = _lock_files(item.config)
    if files is None:
        return (yield)
    exclusive = item.get_closest_marker("exclusive") is not None
    turnstile = os.open(files[0], os.O_RDWR | os.O_CREAT, 0o644)
    running = os.open(files[1], os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        try:
            fcntl.flock(running, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        finally:
            if not exclusive:
                fcntl.flock(turnstile, fcntl.LOCK_UN)
        return (yield)
    finally:
        os.close(running)  # closing releases the locks
        os.close(turnstile)
