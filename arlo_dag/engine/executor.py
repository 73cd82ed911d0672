"""Executors carry a :class:`~arlo_dag.engine.dag.Plan` out: :class:`SerialExecutor` in this process,
:class:`DaskExecutor` on a Dask cluster (a ``LocalCluster`` by default, or one at an address).

Both run every node through :func:`~arlo_dag.engine.node_run.execute_node`: load the node's entry from
the store when it is there (a *hit*), else run the stage and store its output (a *miss*).  A node whose
params cannot be hashed runs uncached.  A stage that raises stores nothing; finished upstream entries
stay.  The serial executor writes each entry in the background while the next stage runs and waits
for the writes before it returns; a Dask stage task writes its entry before it returns, and tasks are
keyed by cache key so that concurrent runs on one cluster share identical stages.
"""

import hashlib
import time
from dataclasses import dataclass, replace

from arlo_dag.core.errors import ArloValueError, SchedulerUnreachableError
from arlo_dag.core.threads import use_one_torch_thread
from arlo_dag.engine.node_run import StageRecord, execute_node
from arlo_dag.engine.writer import PendingWrites

__all__ = ["StageRecord", "RunResult", "SerialExecutor", "DaskExecutor", "execute_node", "make_executor",
           "check_scheduler_address", "check_workers"]


@dataclass
class RunResult:
    """The outputs of a run (by node name), its records in plan order, and the final output."""

    outputs: dict
    records: list
    output: object

    @property
    def hits(self):
        return [r.name for r in self.records if r.status == "hit"]

    @property
    def misses(self):
        return [r.name for r in self.records if r.status != "hit"]


def _warn_uncached(plan, logger):
    for node in plan.nodes:
        if node.key is None and logger is not None:
            logger.warning(f"Stage {node.label} is not cached: {node.unhashable_reason}.")


class SerialExecutor:
    """Run a plan's nodes one after another in this process.

    Args:
        progress (bool, True): show a progress bar over the stages.
    """

    n_workers = 1

    def __init__(self, progress=True):
        self.progress = progress

    def run(self, plan, store, logger=None, progress=None):
        """Run ``plan`` against ``store`` (None: no cache) and return a :class:`RunResult`."""
        _warn_uncached(plan, logger)
        show = self.progress if progress is None else progress
        outputs, records, results = {}, [], {}
        bar = _progress(len(plan.nodes), show, "stages")
        writes = PendingWrites()  # each entry is written while the next stage runs
        try:
            for node in plan.nodes:
                if bar is not None:
                    bar.set_postfix_str(node.label)
                up = results.get(node.upstream)
                ins = {k: results[v] for k, v in node.inputs.items()}
                output, holder, record = execute_node(node, up, plan.source, store, ins, writes=writes)
                results[node.name] = (output, holder, record)
                outputs[node.name] = output
                records.append(record)
                if bar is not None:
                    bar.update(1)
        except BaseException:
            writes.wait(raise_errors=False)  # the finished upstream entries stay; the stage's error is raised
            raise
        finally:
            if bar is not None:
                bar.close()
        writes.wait()
        return RunResult(outputs=outputs, records=records, output=outputs[plan.output] if plan.nodes else None)

    def map(self, fn, *iterables):
        """``[fn(*args) for args in zip(*iterables)]`` (the tuners' interface)."""
        return [fn(*args) for args in zip(*iterables)]

    def close(self):
        pass


def _progress(total, show, unit):
    if not show:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit=unit, leave=False, dynamic_ncols=True)




def _dask_execute(node, upstream, source, store, inputs=None):
    use_one_torch_thread()
    # written before the task returns: the worker may be shut down as soon as it has
    return execute_node(node, upstream, source, store, inputs, writes=PendingWrites(background=False))


def _task_key(node, store):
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
        cluster (object, None): a ``distributed`` cluster object to run on (a ``LocalCluster``, a
            ``dask_jobqueue.SLURMCluster``, a Kubernetes cluster: anything ``distributed.Client(cluster)``
            takes); the executor connects a client to it and closes both when it is closed.
        timeout (float, 10): seconds to wait for the scheduler.
        retries (int, 2): times a task lost with its worker is retried elsewhere.
        memory_limit (str, int, float, None): the local cluster's memory limit per worker, as
            ``LocalCluster`` takes it (``'2GiB'``, bytes, a fraction of the machine, ``0``: none); None
            keeps Dask's default, the machine's memory divided by the workers, which on a small machine
            with many workers is below what a worker that imports MushroomRL occupies (~480 MiB
            resident, much of it torch's shared pages): Dask's nannies then restart it.

    Raises:
        SchedulerUnreachableError: the scheduler at ``address`` did not answer (the message names it).
        ArloValueError: ``memory_limit`` given with ``address``, ``client`` or ``cluster`` (it sizes a local
            cluster); more than one of ``address``, ``client`` and ``cluster``.
        SchedulerUnreachableError: ``cluster``'s scheduler did not answer within ``timeout``.
    """

    def __init__(self, address=None, n_workers=None, client=None, timeout=10, retries=2, memory_limit=None,
                 cluster=None):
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
        self._cluster = None
        if address is not None:
            self._connect()
        elif cluster is not None:
            from distributed import Client

            self._cluster = cluster  # closed with the executor
            try:
                self._client = Client(cluster, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                raise SchedulerUnreachableError(f"Could not connect to the cluster {cluster!r} within {timeout} s: "
                                                f"{exc}") from exc

    def _connect(self):
        """Check the address, ask it for its identity within ``timeout`` seconds, then connect.

        The probe (tcp:// addresses; other schemes need the client's security settings) bounds the
        wait: a listener that accepts TCP connections but does not speak Dask's protocol would
        otherwise keep ``Client()`` waiting for minutes.

        Raises:
            ArloValueError: a malformed address (see :func:`check_scheduler_address`).
            SchedulerUnreachableError: nothing answered as a Dask scheduler within ``timeout``.
        """
        from distributed import Client

        check_scheduler_address(self.address)
        unreachable = (f"Could not reach a Dask scheduler at {self.address!r} within {self.timeout} s (is "
                       "`dask scheduler` running there, and is that its tcp:// address, not the dashboard's?)")
        if "://" not in self.address or self.address.startswith("tcp://"):  # tls/ucx/ws need Client's security
            try:
                identity = _probe_scheduler(self.address, self.timeout)
            except Exception as exc:  # timeouts, refused connections, a peer speaking another protocol
                raise SchedulerUnreachableError(f"{unreachable}: {type(exc).__name__}: {exc}") from exc
            if not isinstance(identity, dict) or identity.get("type") != "Scheduler":
                raise SchedulerUnreachableError(f"{unreachable}: it answered as {identity!r:.80}, not as a "
                                                "scheduler.")
        try:
            self._client = Client(self.address, timeout=self.timeout)
        except (OSError, TimeoutError) as exc:
            raise SchedulerUnreachableError(f"{unreachable}: {exc}") from exc

    @property
    def client(self):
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
    def n_workers(self):
        """The cluster's worker threads now (``client.nthreads()``: a light call)."""
        return max(1, sum(int(n) for n in self.client.nthreads().values()))

    def run(self, plan, store, logger=None, progress=None):
        """Run ``plan`` with each node as a Dask task chained to its upstream's future.

        A cached node's task is keyed by its cache key (and the store), so runs in flight at the same
        time on this cluster that need the same stage share one task: it runs once.  Uncached and
        forced nodes get keys of their own.
        """
        _warn_uncached(plan, logger)
        futures = {}
        for node in plan.nodes:
            up = futures.get(node.upstream)
            light = replace(node, key_parts={})  # the key's parts (code trace) stay with the driver
            ins = {k: futures[v] for k, v in node.inputs.items()}
            futures[node.name] = self.client.submit(_dask_execute, light, up, plan.source, store, ins, pure=False,
                                                    retries=self.retries, key=_task_key(node, store))
        done = self.client.gather([futures[n.name] for n in plan.nodes])
        outputs = {n.name: d[0] for n, d in zip(plan.nodes, done)}
        records = [replace(d[2], name=n.name, label=n.label) for n, d in zip(plan.nodes, done)]
        return RunResult(outputs=outputs, records=records, output=outputs[plan.output] if plan.nodes else None)

    def submit(self, fn, *args, **kwargs):
        """Submit one task (``pure=False``, retried if its worker is lost); returns a future."""
        return self.client.submit(fn, *args, pure=False, retries=self.retries, **kwargs)

    def map(self, fn, *iterables):
        """Run ``fn`` over the iterables on the cluster and gather the results (DEAP's ``map``)."""
        return self.client.gather(self.client.map(fn, *iterables, pure=False, retries=self.retries))

    def close(self):
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._client = self._cluster = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __getstate__(self):
        raise TypeError("A DaskExecutor cannot be pickled; pass its address instead.")


_SCHEDULER_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss", "inproc")


def check_scheduler_address(address):
    """Raise ArloValueError unless ``address`` looks like a Dask scheduler address:
    ``SCHEME://HOST:PORT`` with a Dask scheme (tcp, tls, ucx, ws, wss) or ``HOST:PORT``
    (tcp implied); ``inproc://...`` addresses are accepted as they are."""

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


def _probe_scheduler(address, timeout):
    """The scheduler's ``identity()``, asked on a private event loop and given up after ``timeout`` s."""
    import asyncio
    import concurrent.futures

    from distributed.core import rpc

    async def ask():
        async with rpc(address, timeout=timeout) as remote:
            return await remote.identity()

    async def bounded():
        return await asyncio.wait_for(ask(), timeout)

    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:  # works under a running loop too
        return pool.submit(asyncio.run, bounded()).result(timeout=timeout + 5)


def check_workers(workers):
    """Raise ArloValueError unless ``workers`` is None or an int >= 1."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ArloValueError(f"'workers' must be an int >= 1 (1: run serially), got {workers!r}.")
    return workers


def make_executor(workers=None, scheduler=None, progress=True, cluster=None):
    """The executor the CLI options ask for: Dask when ``cluster``, ``scheduler`` or ``workers`` > 1, else serial.

    Args:
        workers (int, None): LocalCluster worker processes (None or 1: serial).
        scheduler (str, None): the address of an existing scheduler (wins over ``workers``).
        progress (bool, True): progress bars of the serial executor.
        cluster (object, None): a ``distributed`` cluster object (or a ``Client``) to run on (wins over
            ``workers``; see :class:`DaskExecutor`).

    Raises:
        ArloValueError: ``workers`` not an int >= 1; a malformed ``scheduler`` address (both
            checked before anything starts).
        SchedulerUnreachableError: no Dask scheduler answers at ``scheduler``.
    """
    check_workers(workers)
    if cluster is not None:
        if scheduler is not None:
            raise ArloValueError("Give a cluster object or a scheduler address, not both.")
        if hasattr(cluster, "submit") and hasattr(cluster, "nthreads"):  # a distributed.Client already
            return DaskExecutor(client=cluster)
        return DaskExecutor(cluster=cluster)
    if scheduler is not None:
        return DaskExecutor(address=scheduler)  # its _connect checks the address before anything starts
    if workers is not None and workers > 1:
        return DaskExecutor(n_workers=workers)
    return SerialExecutor(progress=progress)
