"""Runs spread over worker processes on this machine, or over a Ray cluster: how every sweep is run.

A run is a picklable input and a module-level function of it. The function builds what it needs in its
own process (its MuJoCo world, its rendering context) and draws everything from the run's own seed, so
a run gives the same figures wherever it runs. Results come back in the inputs' order, whatever order
the runs end in; ``on_result`` sees each as it ends, so a table can be written row by row.

On this machine the workers are ``concurrent.futures`` processes, started fresh (``spawn``: a forked
EGL context is not safe). At most one run per worker is in flight, so a worker that dies (killed, or
crashed in native code) takes only the runs in flight with it: each of those is run once more, alone
in a fresh process, and a run that kills that one too is recorded as crashed with the reason. On a Ray
cluster, workers, placement and the retry are Ray's (``max_retries=1``).
"""

from __future__ import annotations

import multiprocessing
import os
import socket
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

RAY_CONNECT_S = 8.0  # a Ray address that does not answer within this is refused (the bound: 10 s)
# One thread per worker: the workers are the parallelism. llvmpipe renders in the calling thread at 0
# (at 1 it still hands each frame to one more thread), OpenCV's and the BLAS's pools stay at one. A
# serial run keeps the machine's defaults: there llvmpipe's threads use 1.5 of two cores.
WORKER_ENV = {
    "LP_NUM_THREADS": "0",
    "OPENCV_FOR_THREADS_NUM": "1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
CRASHED = "its worker process ended abruptly twice, the second time with this run alone in it (killed, or crashed)"


def cores() -> int:
    """The cores this process may run on (the default number of workers)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class Crashed:
    """The result of a run whose worker died under it twice: recorded, never dropped."""

    reason: str


class PoolError(ValueError):
    """The runs cannot start: a Ray address that does not answer, Ray not installed, a bad worker count."""


@dataclass(frozen=True)
class Pool:
    """Where a benchmark's runs go: ``workers`` processes on this machine, or Ray tasks at ``ray``."""

    workers: int = 1
    ray: str | None = None

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], desc: str = "runs") -> list[Any]:
        """``fn`` of each item in order; a run whose worker died twice is an error here (a benchmark's
        figures are over every run, so it cannot leave one out)."""
        items = list(items)
        out = run_all(fn, items, self.workers, self.ray, desc=desc)
        lost = [items[i] for i, r in enumerate(out) if isinstance(r, Crashed)]
        if lost:
            raise RuntimeError(f"{len(lost)} {desc} lost: {CRASHED} (the first: {lost[0]!r})")
        return out


def run_all(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    workers: int = 1,
    ray: str | None = None,
    on_result: Callable[[int, Any], None] | None = None,
    desc: str = "runs",
    progress: bool | None = None,
) -> list[Any]:
    """``fn`` of every item, in the items' order. ``workers`` processes here (1: in this process), or Ray
    tasks on the cluster at ``ray`` ("local" starts one here with ``workers`` CPUs). A crashed run's
    result is a ``Crashed``. ``progress``: a bar with an ETA on stderr (None: only on a terminal)."""
    if workers < 1:
        raise PoolError(f"workers must be at least 1, not {workers}")
    from tqdm import tqdm

    results: list[Any] = [None] * len(items)
    disable = None if progress is None else not progress  # tqdm's None: only on a terminal
    with tqdm(total=len(items), desc=desc, unit="run", disable=disable, file=sys.stderr, dynamic_ncols=True) as bar:

        def finish(i: int, r: Any) -> None:
            results[i] = r
            bar.update(1)
            if on_result is not None:
                on_result(i, r)

        if ray is not None:
            _on_ray(fn, items, ray, workers, finish)
        elif workers == 1:
            for i, item in enumerate(items):
                finish(i, fn(item))
        else:
            on_processes(fn, items, workers, finish)
    return results


def _pool(workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(
        workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_env, initargs=(WORKER_ENV,)
    )


def _worker_env(env: dict[str, str]) -> None:
    # before the run's function is unpickled, so before its modules (MuJoCo, numba) are imported
    os.environ.update(env)
    os.environ.setdefault("MUJOCO_GL", "egl")


def on_processes(fn, items, workers: int, finish: Callable[[int, Any], None]) -> None:
    """``finish(i, fn(items[i]))`` for every item, over ``workers`` spawned processes (one: the runs one
    after another, but in a worker's process and with its one thread)."""
    queue = deque(range(len(items)))
    while queue:
        suspects: list[int] = []
        with _pool(workers) as ex:
            inflight: dict = {}
            while queue or inflight:
                while queue and len(inflight) < workers and not suspects:
                    i = queue.popleft()
                    inflight[ex.submit(fn, items[i])] = i
                if not inflight:
                    break
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for f in done:
                    i = inflight.pop(f)
                    try:
                        r = f.result()
                    except BrokenProcessPool:
                        suspects.append(i)
                        continue
                    finish(i, r)
        # a worker died: the runs it may have taken with it, each once more and alone
        for i in sorted(suspects):
            with _pool(1) as ex:
                try:
                    r = ex.submit(fn, items[i]).result()
                except BrokenProcessPool:
                    r = Crashed(CRASHED)
            finish(i, r)


def check_ray_address(address: str, timeout_s: float = RAY_CONNECT_S) -> None:
    """Refuse, within ``timeout_s``, a cluster address ("HOST:PORT" or "ray://HOST:PORT") where no Ray
    cluster answers; "local" and "auto" are Ray's own to find."""
    if address in ("local", "auto"):
        return
    deadline = time.monotonic() + timeout_s
    hostport = address.removeprefix("ray://")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise PoolError(f"--ray {address}: not a cluster address (HOST:PORT, ray://HOST:PORT, auto or local)")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise PoolError(f"--ray {address}: the cluster does not answer ({e.strerror or e})") from None
    if address.startswith("ray://"):
        return  # a Ray client server: only ray.init speaks its protocol
    # Something takes the connection: ask it for Ray's cluster id, as ray.init would. Ray's own retries
    # go on for 20 to 40 s at a port that is not Ray's, so the question waits only until the deadline.
    try:
        from ray._raylet import GcsClient
    except ImportError:  # another Ray's internals: ray.init will say
        return
    answer: list[BaseException | None] = []

    def ask() -> None:
        try:
            GcsClient(address=hostport)
            answer.append(None)
        except Exception as e:  # Ray's RpcError, or its timeout
            answer.append(e)

    asking = threading.Thread(target=ask, daemon=True)  # left to Ray's own timeout if it does not return
    asking.start()
    asking.join(max(0.5, deadline - time.monotonic()))
    if not answer:
        raise PoolError(f"--ray {address}: no Ray cluster answers there within {timeout_s:g} s")
    if answer[0] is not None:
        raise PoolError(f"--ray {address}: what answers there is not a Ray cluster ({answer[0]})")


def _on_ray(fn, items, address: str, workers: int, finish: Callable[[int, Any], None]) -> None:
    try:
        import ray
    except ImportError:
        raise PoolError("--ray needs Ray, which is not installed: pip install -e '.[cluster]'") from None
    check_ray_address(address)
    local = address == "local"
    try:
        ray.init(
            address=None if local else address,
            num_cpus=workers if local else None,
            include_dashboard=False,
            log_to_driver=False,
            runtime_env={"env_vars": {**WORKER_ENV, "MUJOCO_GL": "egl"}},
            ignore_reinit_error=True,
        )
    except Exception as e:  # Ray's own errors for an address with no cluster behind it
        raise PoolError(f"--ray {address}: {e}") from None
    try:
        task = ray.remote(num_cpus=1, max_retries=1)(fn)
        refs = {task.remote(item): i for i, item in enumerate(items)}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                i = refs.pop(ref)
                try:
                    r = ray.get(ref)
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as e:
                    r = Crashed(f"its Ray worker died twice ({type(e).__name__})")
                finish(i, r)
    finally:
        if local:
            ray.shutdown()
