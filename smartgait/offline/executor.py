"""Where offline sweeps run: a local process pool by default, a Dask cluster on request.

Both give ``map_unordered(function, items)``, yielding (item, result) as results come in,
so a build script can show progress and write results as they arrive. ``function`` must
be a module-level (picklable) function.
"""

from __future__ import annotations

import concurrent.futures
import os
from collections.abc import Callable, Iterable, Iterator


class LocalExecutor:
    """A process pool on this machine (``workers`` processes, default: all cores)."""

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1
        self.description = f"local process pool, {self.workers} workers"

    def map_unordered(self, function: Callable, items: Iterable) -> Iterator:
        items = list(items)
        if self.workers == 1:
            for item in items:
                yield item, function(item)
            return
        with concurrent.futures.ProcessPoolExecutor(self.workers) as pool:
            futures = {pool.submit(function, item): item for item in items}
            for future in concurrent.futures.as_completed(futures):
                yield futures[future], future.result()


class DaskExecutor:
    """A Dask distributed cluster at ``scheduler_address`` (e.g. tcp://host:8786).

    The workers need smartgait installed (and the same models/ directory)."""

    def __init__(self, scheduler_address: str, timeout: float = 30.0):
        try:
            from distributed import Client
        except ImportError as e:
            raise RuntimeError(
                "--dask-scheduler needs Dask's distributed package: pip install -e '.[dask]'"
            ) from e
        self._client = Client(scheduler_address, timeout=timeout)
        workers = len(self._client.scheduler_info().get("workers", {}))
        self.description = f"Dask cluster at {scheduler_address}, {workers} workers"

    def map_unordered(self, function: Callable, items: Iterable) -> Iterator:
        from distributed import as_completed

        items = list(items)
        futures = self._client.map(function, items, pure=False)
        index = {future.key: item for future, item in zip(futures, items, strict=True)}
        for future in as_completed(futures):
            yield index[future.key], future.result()

    def close(self) -> None:
        self._client.close()


def make_executor(dask_scheduler: str | None = None, workers: int | None = None):
    """The executor the user asked for."""
    if dask_scheduler:
        return DaskExecutor(dask_scheduler)
    return LocalExecutor(workers)
