"""Where independent jobs run: here, one after another (``SerialExecutor``), or as Ray tasks
on this machine's cores or a cluster (``RayExecutor``).

Both offer the same four calls: ``submit(fn, *args)`` -> handle, ``wait(handles, timeout)`` ->
(done, pending), ``result(handle)``, and ``map(fn, items, out=...)`` -> results in input order.

``map(..., out=FOLDER)`` is for jobs that write files: ``fn(item, folder)`` gets a folder to write
into. Serially that is ``FOLDER`` itself; as a Ray task it is a scratch folder on the worker (which
may be another machine), whose files travel back with the result and are written below ``FOLDER``
by the driver. So the same job function gives the same files both ways.

Every Ray task runs with one CPU and one torch thread (Ray's default ``OMP_NUM_THREADS=1``), and is
retried ``max_retries`` times when its worker process dies. Ray is imported only here, and only
when a ``RayExecutor`` is made.
"""

from __future__ import annotations

import os
import socket
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from torchrc.distributed.extra import require
from torchrc.errors import ClusterError, TaskError

__all__ = ["SerialExecutor", "RayExecutor", "make_executor", "collect_files",
           "write_files"]


def collect_files(root: Path) -> dict[str, bytes]:
    """Every file below a folder, read into memory.

    Parameters
    ----------
    root : Path
        The folder.

    Returns
    -------
    dict of str to bytes
        {path relative to ``root`` (posix): contents}, sorted by path.
    """
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(Path(root).rglob("*")) if p.is_file()}


def write_files(root: Path, files: dict[str, bytes]) -> None:
    """Write files below a folder, each atomically (temporary file + rename).

    Parameters
    ----------
    root : Path
        The folder (created as needed).
    files : dict of str to bytes
        {relative path: contents}, as ``collect_files`` returns.

    Raises
    ------
    ValueError
        A path that is absolute or leaves ``root`` (``..``).
    """
    root = Path(root)
    for rel, data in files.items():
        path = root / rel
        if ".." in Path(rel).parts or Path(rel).is_absolute():
            raise ValueError(f"a job returned a file outside its folder: {rel!r}")
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)


def _in_scratch(fn: Callable, item: Any) -> tuple[Any, dict[str, bytes]]:
    """Run ``fn(item, scratch)`` in a fresh folder; return its result and the files it wrote."""
    with tempfile.TemporaryDirectory(prefix="torchrc-job-") as tmp:
        result = fn(item, Path(tmp))
        return result, collect_files(Path(tmp))


class _Done:
    """A finished serial job: its value or its exception."""

    __slots__ = ("value", "error")

    def __init__(self, fn: Callable, args: tuple):
        self.value, self.error = None, None
        try:
            self.value = fn(*args)
        except Exception as exc:  # kept, re-raised by result() like a failed Ray task
            self.error = exc


class SerialExecutor:
    """Jobs run in this process, in submission order, when submitted."""

    workers = 1

    def submit(self, fn: Callable, *args: Any) -> _Done:
        """Run ``fn(*args)`` now.

        Parameters
        ----------
        fn : callable
            The job.
        *args
            Its arguments.

        Returns
        -------
        handle
            The finished job (its value or exception, re-raised by ``result``).
        """
        return _Done(fn, args)

    def wait(self, handles: list, timeout: float | None = None) -> tuple[list, list]:
        """Every serial job is finished when submitted.

        Parameters
        ----------
        handles : list
            Handles from ``submit``.
        timeout : float, optional
            Ignored.

        Returns
        -------
        tuple of list
            ``(done, pending)``: all of ``handles``, none.
        """
        return list(handles), []

    def cancel(self, handle: _Done) -> None:
        """Nothing to stop: the job has finished.

        Parameters
        ----------
        handle : handle
            From ``submit``.
        """

    def result(self, handle: _Done) -> Any:
        """The job's value.

        Parameters
        ----------
        handle : handle
            From ``submit``.

        Returns
        -------
        Any
            What the job returned.

        Raises
        ------
        TaskError
            The job raised (the exception is its cause).
        """
        if handle.error is not None:
            raise TaskError(f"job failed: {handle.error}") from handle.error
        return handle.value

    def map(self, fn: Callable, items: Iterable, out: Path | None = None,
            progress: Callable[[], None] | None = None) -> list:
        """Run ``fn`` on every item, in order (errors propagate as raised: the serial path
        behaves like a plain loop).

        Parameters
        ----------
        fn : callable
            ``fn(item)``, or ``fn(item, out)`` with ``out``.
        items : iterable
            The jobs' inputs.
        out : Path, optional
            The folder the jobs write into.
        progress : callable, optional
            Called after each job.

        Returns
        -------
        list
            The results in the order of ``items``.
        """
        results = []
        for item in items:
            results.append(fn(item) if out is None else fn(item, Path(out)))
            if progress is not None:
                progress()
        return results

    def close(self) -> None:
        """Nothing to release."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_address(address: str, timeout: float = 5.0) -> None:
    """A ``host:port`` address must accept a TCP connection before Ray is asked to join it."""
    host, sep, port = address.rpartition(":")
    if address in ("auto", "local") or address.startswith(("ray://", "anyscale://")) or not sep:
        return
    try:
        port_n = int(port)
    except ValueError:
        raise ClusterError(f"Ray address {address!r} is not host:port") from None
    try:
        with socket.create_connection((host, port_n), timeout=timeout):
            pass
    except OSError as exc:
        raise ClusterError(f"no Ray cluster answers at {address} ({exc.strerror or exc}); start "
                           "one with 'ray start --head' or check --address") from None


class RayExecutor:
    """Jobs as Ray tasks (one CPU each).

    Parameters
    ----------
    workers : int, optional
        With no ``address``: start a local Ray on this machine with this many CPUs (default: all
        cores). With ``address``: at most this many jobs at once (default: the cluster's CPUs).
    address : str, optional
        Join a running cluster (``host:port`` of its head, or ``"auto"``).
    max_retries : int
        Times a task is re-run when its worker process dies.

    Raises
    ------
    ValueError
        ``workers`` is not a positive integer.
    ClusterError
        Ray cannot start, or no cluster answers at ``address``.
    """

    def __init__(self, workers: int | None = None, address: str | None = None,
                 max_retries: int = 1) -> None:
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                    or workers < 1):
            raise ValueError(f"--workers must be a positive integer, got {workers!r}")
        if not address:
            # a local cluster stays on the loopback interface: Ray otherwise replaces 127.0.0.1
            # by the machine's address (read once, when ray is first imported)
            os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        ray = require("ray", "running on Ray (--workers / --address)")
        self._ray = ray
        self._owns = False
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                  "configure_logging": False}
            if address:
                _check_address(address)
                kw["address"] = address
            else:
                kw.update(num_cpus=workers or os.cpu_count() or 1, _node_ip_address="127.0.0.1")
            for attempt in range(1 if address else 2):   # a local start on a loaded machine
                try:                                          # can miss Ray's 30-s raylet wait
                    ray.init(**kw)
                    break
                except Exception as exc:
                    ray.shutdown()
                    if attempt == (0 if address else 1):
                        where = f"at {address}" if address else "on this machine"
                        raise ClusterError(f"cannot start or join Ray {where}: "
                                           f"{str(exc).splitlines()[0] if str(exc) else exc!r}"
                                           ) from None
            self._owns = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = min(workers, cpus) if (workers and address) else (workers or cpus)
        self.max_retries = max_retries
        self._remote: dict[Callable, Any] = {}

    def _task(self, fn: Callable):
        if fn not in self._remote:
            self._remote[fn] = self._ray.remote(num_cpus=1, max_retries=self.max_retries,
                                                retry_exceptions=False)(fn)
        return self._remote[fn]

    def submit(self, fn: Callable, *args: Any) -> Any:
        """Start ``fn(*args)`` as a Ray task (one CPU, retried when its worker dies).

        Parameters
        ----------
        fn : callable
            The job (picklable, importable on the workers).
        *args
            Its arguments (they travel to the worker).

        Returns
        -------
        ray.ObjectRef
            The task's handle.
        """
        return self._task(fn).remote(*args)

    def wait(self, handles: list, timeout: float | None = None) -> tuple[list, list]:
        """Wait until one task has finished, or ``timeout`` seconds.

        Parameters
        ----------
        handles : list
            Handles from ``submit``.
        timeout : float, optional
            Seconds; None waits for one.

        Returns
        -------
        tuple of list
            ``(done, pending)`` (``ray.wait`` with ``num_returns=1``).
        """
        if not handles:
            return [], []
        return self._ray.wait(list(handles), num_returns=1, timeout=timeout)

    def cancel(self, handle: Any) -> None:
        """Stop a task that is still running (its worker process is killed).

        Parameters
        ----------
        handle : ray.ObjectRef
            From ``submit``.
        """
        self._ray.cancel(handle, force=True)

    def result(self, handle: Any) -> Any:
        """The task's value.

        Parameters
        ----------
        handle : ray.ObjectRef
            From ``submit``.

        Returns
        -------
        Any
            What the job returned.

        Raises
        ------
        TaskError
            The job raised, or its worker died more often than ``max_retries``.
        """
        try:
            return self._ray.get(handle)
        except self._ray.exceptions.RayError as exc:
            cause = getattr(exc, "cause", None) or exc
            raise TaskError(f"job failed: {str(cause).splitlines()[0] if str(cause) else cause!r}"
                             ) from exc

    def map(self, fn: Callable, items: Iterable, out: Path | None = None,
            progress: Callable[[], None] | None = None) -> list:
        """Run ``fn`` on every item as Ray tasks, at most ``workers`` in flight.

        Parameters
        ----------
        fn : callable
            ``fn(item)``, or with ``out`` ``fn(item, scratch)`` in a scratch folder on the worker.
        items : iterable
            The jobs' inputs.
        out : Path, optional
            The files each job wrote to its scratch folder are written below ``out`` here.
        progress : callable, optional
            Called after each job.

        Returns
        -------
        list
            The results in the order of ``items``.

        Raises
        ------
        TaskError
            A job failed (the other tasks are cancelled).
        """
        items = list(items)
        handles: dict[Any, int] = {}
        results: list = [None] * len(items)
        todo = iter(enumerate(items))

        def start() -> None:
            nxt = next(todo, None)
            if nxt is not None:
                i, item = nxt
                handles[self.submit(_in_scratch, fn, item) if out is not None
                        else self.submit(fn, item)] = i

        for _ in range(self.workers):
            start()
        try:
            while handles:
                done, _ = self.wait(list(handles))
                for h in done:
                    i = handles.pop(h)
                    value = self.result(h)
                    if out is not None:
                        value, files = value
                        write_files(Path(out), files)
                    results[i] = value
                    if progress is not None:
                        progress()
                    start()
        except BaseException:   # a failed job or Ctrl-C: the other tasks are stopped too
            for h in handles:
                self.cancel(h)
            raise
        return results

    def close(self) -> None:
        """Shut down the Ray this executor started (a cluster joined stays up)."""
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns = False

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_executor(workers: int | None = None, address: str | None = None,
                  max_retries: int = 1) -> SerialExecutor | RayExecutor:
    """The executor for ``--workers`` / ``--address``.

    Parameters
    ----------
    workers : int, optional
        Local Ray CPUs (or the most tasks at once on a cluster).
    address : str, optional
        A Ray cluster to join (``host:port`` or ``"auto"``).
    max_retries : int
        Re-runs of a task whose worker died.

    Returns
    -------
    SerialExecutor or RayExecutor
        Serial (Ray not imported) when neither ``workers`` nor ``address`` is given.

    Raises
    ------
    ClusterError
        Ray cannot start, or no cluster answers at ``address``.
    """
    if workers is None and address is None:
        return SerialExecutor()
    return RayExecutor(workers=workers, address=address, max_retries=max_retries)
