"""Where the tile tasks run: a dask.distributed Client (a LocalCluster or an existing scheduler), or here."""

from __future__ import annotations

import os

from stoneline.errors import InvalidParameterError, ResourceError, StonelineError


class _Done:
    """A finished task's value, or the exception it raised (raised again by :meth:`result`, as a future does)."""

    def __init__(self, value=None, error: BaseException | None = None):
        self._value = value
        self._error = error

    def result(self):
        if self._error is not None:
            raise self._error
        return self._value


class InlineExecutor:
    """Runs each submitted task at once, here (the same code path as a cluster, without one)."""

    def submit(self, fn, *args, **kwargs):
        args = [a.result() if isinstance(a, _Done) else a for a in args]  # as dask passes a future's value
        try:
            return _Done(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - kept for result(), where a cluster's future raises it
            return _Done(error=exc)

    def gather(self, futures):
        return [f.result() for f in futures]

    def close(self):
        pass


class DaskExecutor:
    """Tasks on a ``distributed.Client``: a new LocalCluster, or the scheduler at ``address``."""

    def __init__(self, address: str | None = None, n_workers: int | None = None, quiet: bool = True):
        import logging

        from distributed import Client, LocalCluster

        if quiet:
            for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker"):
                logging.getLogger(name).setLevel(logging.ERROR)
        self.cluster = None
        if address is None:
            n = n_workers or max(1, min(os.cpu_count() or 1, 4))
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, memory_limit=0,
                                        dashboard_address=":0", silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(address, timeout=20)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InvalidParameterError(f"scheduler {address}: cannot connect ({exc})",
                                            params=("scheduler",)) from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def submit(self, fn, *args, **kwargs):
        return self.client.submit(fn, *args, pure=False, **kwargs)

    def gather(self, futures):
        return self.client.gather(futures)

    def run_everywhere(self, fn, *args) -> None:
        """``fn(*args)`` on every worker (e.g. removing their copies of the tile states); errors ignored."""
        try:
            self.client.run(fn, *args)
        except Exception:  # noqa: BLE001 - a worker gone already: its disk is its own
            pass

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def collect(executor, futures, stage, progress, consume=None, path=None) -> list:
    """The results of ``futures`` in order, reporting each as it finishes.

    With ``consume``, ``consume(index, result)`` is called as each finishes
    and its return value is kept instead of the result.  A task that
    failed ends the run with its error, naming ``path``: a
    :class:`~stoneline.errors.StonelineError` as it is (exit 3 or 4), a
    worker that kept dying (out of memory, killed) as a
    :class:`~stoneline.errors.ResourceError`.
    """
    total = len(futures)
    out = [None] * total
    progress(stage, 0, total)
    for done, (i, f) in enumerate(_as_completed(executor, futures), start=1):
        try:
            r = f.result()
        except StonelineError as exc:
            raise type(exc)(_named(path, exc), params=exc.params, skip=exc.skip) from None
        except Exception as exc:  # noqa: BLE001 - the scheduler's own failures
            if type(exc).__name__ != "KilledWorker":
                raise
            raise ResourceError(_named(path, f"a worker died running {stage} ({exc}); it may have run out of "
                                              "memory: use tiles auto, more tiles or fewer workers"),
                                params=("tiles", "workers")) from None
        out[i] = consume(i, r) if consume is not None else r
        if hasattr(f, "release"):
            f.release()
        progress(stage, done, total)
    return out


def _named(path, exc) -> str:
    text = str(exc)
    return text if path is None or text.startswith(str(path)) else f"{path}: {text}"


def _as_completed(executor, futures):
    """(index, future) pairs as the futures finish (in order, here)."""
    if isinstance(executor, DaskExecutor):
        from distributed import as_completed

        where = {f.key: i for i, f in enumerate(futures)}
        for f in as_completed(futures):
            yield where[f.key], f
    else:
        yield from enumerate(futures)
