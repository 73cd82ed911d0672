"""The Dask executor: each node of a plan a task on a Dask cluster (a ``LocalCluster`` by default, or
one at an address, or a cluster object); tuner trials as tasks too.

A stage task writes its entry before it returns, and tasks are keyed by cache key so that concurrent
runs on one cluster share identical stages.  The stages' :class:`~arlo_dag.engine.stage_context.StageContext`
on a worker holds the store (no executor, no logger: neither travels to a worker; progress off).
"""

import hashlib
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from arlo_dag.core.errors import ArloValueError, SchedulerUnreachableError
from arlo_dag.core.threads import use_one_torch_thread
from arlo_dag.engine.executor_base import RunResult, warn_uncached
from arlo_dag.engine.node_run import NodeResult, execute_node
from arlo_dag.engine.stage_context import StageContext
from arlo_dag.engine.writer import PendingWrites

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.dag import Plan, Source, StageNode

__all__ = ["DaskExecutor", "check_scheduler_address"]


def _dask_execute(node: "StageNode", upstream: NodeResult | None, source: "Source", store: "Store | None",
                  inputs: Mapping[str, NodeResult] | None = None, context: StageContext | None = None) -> NodeResult:
    use_one_torch_thread()
    # written before the task returns: the worker may be shut down as soon as it has
    return execute_node(node, upstream, source, store, inputs, writes=PendingWrites(background=False),
                        context=context)


def _task_key(node: "StageNode", store: "Store | None") -> str:
    """The Dask key of a node's task: from its cache key and the store when it is cached (so concurrent
    runs share the task), else unique."""
    if store is None or node.key is None or node.force:
        return f"stage-{node.name}-{time.time_ns()}"
    where = hashlib.sha256(repr(store).encode()).hexdigest()[:8]
    return f"stage-{node.key}-{where}"


class DaskExecutor:
    """Run plans and tuner trials on Dask.

    Args:
        address (str, None): a scheduler address (``tcp://host:port``); None starts a
            ``distributed.LocalCluster`` with ``n_workers`` processes of one thread each.
        n_workers (int, None): workers of the local cluster (default: the number of cores).
        client (distributed.Client, None): an existing client to use instead.
        timeout (float, 10): seconds to wait for the scheduler.
        retries (int, 2): times a task lost with its worker is retried elsewhere.
        memory_limit (str, int, float, None): the local cluster's memory limit per worker, as
            ``LocalCluster`` takes it (``'2GiB'``, bytes, a fraction of the machine, ``0``: none); None
            keeps Dask's default, the machine's memory divided by the workers, which on a small machine
            with many workers is below what a worker that imports MushroomRL occupies (~480 MiB
            resident, much of it torch's shared pages): Dask's nannies then restart it.
        cluster (object, None): a ``distributed`` cluster object to run on (a ``LocalCluster``, a
            ``dask_jobqueue.SLURMCluster``, a Kubernetes cluster: anything ``distributed.Client(cluster)``
            takes); the executor connects a client to it and closes both when it is closed.

    Raises:
        SchedulerUnreachableError: the scheduler at ``address`` did not answer (the message names it), or
            ``cluster``'s scheduler did not answer within ``timeout``.
        ArloValueError: ``memory_limit`` given with ``address``, ``client`` or ``cluster`` (it sizes a local
            cluster); more than one of ``address``, ``client`` and ``cluster``.
    """

    def __init__(self, address: str | None = None, n_workers: int | None = None, client: Any = None,
                 timeout: float = 10, retries: int = 2, memory_limit: Any = None, cluster: Any = None) -> None:
        given = [name for name, v in (("address", address), ("client", client), ("cluster", cluster)) if v is not None]
        if memory_limit is not None and given:
            raise ArloValueError("DaskExecutor: 'memory_limit' sizes the workers of a local cluster; it cannot "
                                 f"be given with '{given[0]}' (set it where that cluster's workers start).")
        if len(given) > 1:
            raise ArloValueError(f"DaskExecutor: give one of 'address', 'client' and 'cluster', not {given}.")
        self.memory_limit = memory_limit
        self.address = address
        self._n_workers = n_workers
        self.timeout = timeout
        self.retries = retries
        self._client = client
        self._cluster: Any = None
        if address is not None:
            self._connect(address)
        elif cluster is not None:
            from distributed import Client

            self._cluster = cluster  # closed with the executor
            try:
                self._client = Client(cluster, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                raise SchedulerUnreachableError(f"Could not connect to the cluster {cluster!r} within {timeout} s: "
                                                f"{exc}") from exc

    def _connect(self, address: str) -> None:
        """Check the address, ask it for its identity within ``timeout`` seconds, then connect.

        The probe (tcp:// addresses; other schemes need the client's security settings) bounds the
        wait: a listener that accepts TCP connections but does not speak Dask's protocol would
        otherwise keep ``Client()`` waiting for minutes.

        Raises:
            ArloValueError: a malformed address (see :func:`check_scheduler_address`).
            SchedulerUnreachableError: nothing answered as a Dask scheduler within ``timeout``.
        """
        from distributed import Client

        check_scheduler_address(address)
        unreachable = (f"Could not reach a Dask scheduler at {address!r} within {self.timeout} s (is "
                       "`dask scheduler` running there, and is that its tcp:// address, not the dashboard's?)")
        if "://" not in address or address.startswith("tcp://"):  # tls/ucx/ws need Client's security
            try:
                identity = _probe_scheduler(address, self.timeout)
            except Exception as exc:  # timeouts, refused connections, a peer speaking another protocol
                raise SchedulerUnreachableError(f"{unreachable}: {type(exc).__name__}: {exc}") from exc
            if not isinstance(identity, dict) or identity.get("type") != "Scheduler":
                raise SchedulerUnreachableError(f"{unreachable}: it answered as {identity!r:.80}, not as a "
                                                "scheduler.")
        try:
            self._client = Client(address, timeout=self.timeout)
        except (OSError, TimeoutError) as exc:
            raise SchedulerUnreachableError(f"{unreachable}: {exc}") from exc

    @property
    def client(self) -> Any:
        """The ``distributed.Client`` (a local cluster is started at the first use when none was given)."""
        if self._client is None:
            import os

            from distributed import Client, LocalCluster

            n = self._n_workers or os.cpu_count() or 1
            limits = {} if self.memory_limit is None else {"memory_limit": self.memory_limit}
            self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                         dashboard_address=None, **limits)
            self._client = Client(self._cluster)
        return self._client

    @property
    def n_workers(self) -> int:
        """The cluster's worker threads now (``client.nthreads()``: a light call)."""
        return max(1, sum(int(n) for n in self.client.nthreads().values()))

    def run(self, plan: "Plan", store: "Store | None", logger: Any = None,
            progress: bool | None = None) -> RunResult:
        """Run ``plan`` with each node as a Dask task chained to its upstream's future.

        A cached node's task is keyed by its cache key (and the store), so runs in flight at the same
        time on this cluster that need the same stage share one task: it runs once.  Uncached and
        forced nodes get keys of their own.

        Args:
            plan (Plan): the plan.
            store (Store, None): the cache.
            logger (Logger, None): warned about each uncached stage (on this process; not sent to workers).
            progress (bool, None): unused (the tasks show no progress).

        Returns:
            RunResult: the outputs and records.

        Raises:
            what a stage raises (``client.gather`` re-raises it).
        """
        warn_uncached(plan, logger)
        context = StageContext(store=store)  # what a worker can be sent: no executor, no logger
        futures: dict[str | None, Any] = {}
        for node in plan.nodes:
            up = futures.get(node.upstream)
            light = replace(node, key_parts={})  # the key's parts (code trace) stay with the driver
            ins = {k: futures[v] for k, v in node.inputs.items()}
            futures[node.name] = self.client.submit(_dask_execute, light, up, plan.source, store, ins, context,
                                                    pure=False, retries=self.retries, key=_task_key(node, store))
        done = self.client.gather([futures[n.name] for n in plan.nodes])
        outputs = {n.name: d[0] for n, d in zip(plan.nodes, done)}
        records = [replace(d[2], name=n.name, label=n.label) for n, d in zip(plan.nodes, done)]
        return RunResult(outputs=outputs, records=records, output=outputs[str(plan.output)] if plan.nodes else None)

    def submit(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """Submit one task (``pure=False``, retried if its worker is lost); returns a future."""
        return self.client.submit(fn, *args, pure=False, retries=self.retries, **kwargs)

    def map(self, fn: Callable[..., Any], *iterables: Iterable[Any]) -> list[Any]:
        """Run ``fn`` over the iterables on the cluster and gather the results (DEAP's ``map``)."""
        return list(self.client.gather(self.client.map(fn, *iterables, pure=False, retries=self.retries)))

    def close(self) -> None:
        """Close the client and the cluster the executor started or was given."""
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._client = self._cluster = None

    def __enter__(self) -> "DaskExecutor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __getstate__(self) -> Any:
        raise TypeError("A DaskExecutor cannot be pickled; pass its address instead.")


_SCHEDULER_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss", "inproc")


def check_scheduler_address(address: Any) -> str:
    """Check that ``address`` looks like a Dask scheduler address.

    ``SCHEME://HOST:PORT`` with a Dask scheme (tcp, tls, ucx, ws, wss) or ``HOST:PORT`` (tcp implied);
    ``inproc://...`` addresses are accepted as they are.

    Args:
        address (str): the address.

    Returns:
        str: ``address``.

    Raises:
        ArloValueError: it does not.
    """
    if not isinstance(address, str) or not address.strip():
        raise ArloValueError(f"'scheduler' must be an address such as tcp://HOST:8786, got {address!r}.")
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    if scheme not in _SCHEDULER_SCHEMES:
        hint = " (http:// is the dashboard's address; the scheduler's is tcp://HOST:8786)" if scheme.startswith(
            "http") else ""
        raise ArloValueError(f"'scheduler' {address!r}: the scheme {scheme!r} is not a Dask one; use one of "
                             f"{[s + '://' for s in _SCHEDULER_SCHEMES]}{hint}.")
    if scheme == "inproc":
        return address
    host, colon, port = rest.rstrip("/").rpartition(":")
    if not colon or not host or not port.isdigit():
        raise ArloValueError(f"'scheduler' {address!r} must be HOST:PORT, e.g. tcp://{rest or 'HOST'}:8786.")
    return address


def _probe_scheduler(address: str, timeout: float) -> Any:
    """The scheduler's ``identity()``, asked on a private event loop and given up after ``timeout`` s."""
    import asyncio
    import concurrent.futures

    from distributed.core import rpc

    async def ask() -> Any:
        async with rpc(address, timeout=timeout) as remote:
            return await remote.identity()

    async def bounded() -> Any:
        return await asyncio.wait_for(ask(), timeout)

    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:  # works under a running loop too
        return pool.submit(asyncio.run, bounded()).result(timeout=timeout + 5)
