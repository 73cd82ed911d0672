"""One tuner trial as a plain, picklable task, and the pool that keeps the executor's workers busy.

:func:`run_trial` is what a Dask worker runs: it learns a deep copy of a block once per seed through
the shared store (unchanged upstream stages are cache hits) and returns a :class:`TrialResult`.  It
never raises: a failing or non-finite trial comes back with ``status='failed'`` and the error text.

:class:`TrialPool` submits trials to a :class:`~arlo_dag.engine.executor.DaskExecutor` (``pure=False``,
retried when a worker is lost) or runs them at once with any other executor, and hands results back
as they finish.
"""

import copy
import os
import socket
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from arlo_dag.core.threads import use_one_torch_thread
from arlo_dag.engine.executor import SerialExecutor
from arlo_dag.tuners.pruning import is_pruned, reporting

if TYPE_CHECKING:
    from arlo_dag.engine.metric import Metric
    from arlo_dag.tuners.pruning import EpochReporter

__all__ = ["TrialResult", "run_trial", "TrialPool", "seed_agent", "tuned_block_indices"]


@dataclass
class TrialResult:
    """What one trial produced.

    Attributes:
        number (int): the trial number; status (str): 'complete', 'failed' or 'pruned' (stopped by the
        tuner's pruner, see :mod:`arlo_dag.tuners.pruning`; ``eval_mean`` is then its last reported value);
        evals (list[float]): the evaluation on each seed; eval_mean / eval_std (float): over seeds;
        seeds (list[int]); seconds (float): the trial's wall time on its worker;
        stage_seconds (float): seconds spent inside stages that ran (cache misses);
        hits / misses (int): stage cache hits and runs; records (list[list[dict]]): per seed, the
        StageRecords; error (str); worker (str): host:pid that ran it;
        pruned_step (int, None): for a pruned trial, the step of its last report.
    """

    # generic field types are strings: the hasher reads a dataclass's field types, and cannot hash list[float]
    number: int
    status: str
    evals: "list[float]" = field(default_factory=list)
    eval_mean: float = float("nan")
    eval_std: float = float("nan")
    seeds: "list[int]" = field(default_factory=list)
    seconds: float = 0.0
    stage_seconds: float = 0.0
    hits: int = 0
    misses: int = 0
    records: "list[list[dict[str, Any]]]" = field(default_factory=list)
    error: str = ""
    worker: str = ""
    pruned_step: "int | None" = None

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (``dataclasses.asdict``)."""
        return asdict(self)


def tuned_block_indices(block: Any) -> list[int]:
    """Indices (in a pipeline) of the blocks that own a ``to_mutate`` hyper-parameter; [0] for a block."""
    blocks = getattr(block, "list_of_block_objects", None)
    if blocks is None:
        return [0]
    out = []
    for i, b in enumerate(blocks):
        if b.is_parametrised and any(hp.to_mutate for hp in (b.get_params() or {}).values()):
            out.append(i)
    return out


def seed_agent(agent: Any, seed: int, metric: "Metric") -> Any:
    """Seed the tuned blocks of ``agent`` (all of a single block) and give it ``metric`` seeded too.

    Untuned upstream blocks keep their seed, so their stages stay cache hits across trials.

    Args:
        agent (Block): a block or a pipeline (changed in place).
        seed (int): the seed.
        metric (Metric): copied, seeded with ``seed`` and set as ``agent.eval_metric``.

    Returns:
        Block: ``agent``.
    """
    m = copy.deepcopy(metric)
    m.set_local_prng(int(seed))
    blocks = getattr(agent, "list_of_block_objects", None)
    if blocks is None:
        agent.set_local_prng(int(seed))
    else:
        for i in tuned_block_indices(agent):
            blocks[i].set_local_prng(int(seed))
        agent.list_of_block_objects_upon_instantiation = copy.deepcopy(blocks)
    agent.eval_metric = m
    return agent




def _evaluation_of(out: Any, agent: Any, data: Any, env: Any, metric: "Metric") -> float:
    if out is not None and out.policy_eval is not None:
        return float(out.policy_eval["eval_mean"])
    m = copy.deepcopy(agent.eval_metric)
    value = m.evaluate(block_res=out, block=agent, train_data=out.train_data if out is not None else data,
                       env=out.env if out is not None and out.env is not None else env)
    return float(value)


def run_trial(number: int, agent: Any, inputs: list[tuple[Any, Any]], seeds: list[int], metric: "Metric", store: Any,
              reporter: "EpochReporter | None" = None) -> TrialResult:
    """Learn and evaluate ``agent`` on each ``(train_data, env)`` of ``inputs`` with the matching seed.

    Args:
        number (int): the trial number (returned as is).
        agent (Block): the block or pipeline with the trial's hyper-parameters set.
        inputs (list[tuple]): ``(train_data, env)`` per seed.
        seeds (list[int]): one seed per input.
        metric (Metric): the tuner's metric; each seed evaluates with a copy seeded by it.
        store (Store, None): the shared cache.
        reporter (EpochReporter, None): installed while each seed learns (see
            :mod:`arlo_dag.tuners.pruning`): the online training reports its epochs to it and its pruner
            may stop the trial (``status='pruned'``).

    Returns:
        TrialResult: never raises; a failure is ``status='failed'`` with the error text.
    """

    use_one_torch_thread()
    start = time.perf_counter()
    res = TrialResult(number=number, status="complete", seeds=[int(s) for s in seeds],
                      worker=f"{socket.gethostname()}:{os.getpid()}")
    try:
        for i, (seed, (data, env)) in enumerate(zip(seeds, inputs)):
            a = seed_agent(copy.deepcopy(agent), seed, metric)
            a.update_verbosity(0) if getattr(a, "verbosity", 0) < 4 else None
            with reporting(None if reporter is None else reporter.for_seed(i, a.eval_metric, len(seeds))):
                out = a.learn(train_data=data, env=env, store=store, executor=SerialExecutor(progress=False),
                              progress=False)
            value = _evaluation_of(out, a, data, env, metric)
            recs = [r.as_dict() for r in (a.last_run.records if a.last_run is not None else [])]
            res.records.append(recs)
            res.hits += sum(r["status"] == "hit" for r in recs)
            res.misses += sum(r["status"] != "hit" for r in recs)
            res.stage_seconds += sum(r["seconds"] for r in recs if r["status"] != "hit")
            if not np.isfinite(value):
                raise FloatingPointError(f"the evaluation is not finite ({value!r})")
            res.evals.append(value)
        res.eval_mean = float(np.mean(res.evals))
        res.eval_std = float(np.std(res.evals))
    except Exception as exc:  # a failing trial is recorded, the tuning goes on
        if reporter is not None and is_pruned(exc):  # stopped by the pruner: its finished epochs stay stored
            res.status, res.pruned_step, res.eval_mean = "pruned", reporter.last_step, reporter.last_value
            res.eval_std, res.seconds = float("nan"), time.perf_counter() - start
            return res
        res.status = "failed"
        res.error = f"{type(exc).__name__}: {exc}"
        res.eval_mean = res.eval_std = float("nan")
        res.records.append([{"traceback": traceback.format_exc(limit=5)}])
    res.seconds = time.perf_counter() - start
    return res


def _identity(obj: Any) -> Any:
    return obj


class TrialPool:
    """Keep up to ``n_slots`` trials in flight on an executor, one per worker thread.

    Args:
        executor (DaskExecutor or SerialExecutor): a DaskExecutor (trials become Dask tasks) or anything
            else (trials run at once, in this process, one after another).

    The cluster's workers (``client.nthreads()``: one light call, not the scheduler's full worker
    report) are looked up at most every ``WORKERS_TTL`` seconds, so that asking ``n_slots`` and
    placing each trial costs no round trip per trial on a large cluster.
    """

    WORKERS_TTL = 2.0

    def __init__(self, executor: Any) -> None:
        self.executor = executor
        self.is_dask: bool = hasattr(executor, "submit") and hasattr(executor, "client")
        self._pending: dict[Any, Any] = {}
        self._placed: dict[Any, str | None] = {}
        self._ready: deque[tuple[Any, Any]] = deque()
        self._workers_seen: dict[str, int] | None = None
        self._workers_at = 0.0

    def _workers(self) -> dict[str, int]:
        """``{address: threads}`` of the cluster's workers (refreshed every ``WORKERS_TTL`` seconds)."""
        now = time.monotonic()
        if self._workers_seen is None or now - self._workers_at > self.WORKERS_TTL:
            self._workers_seen = dict(self.executor.client.nthreads())
            self._workers_at = now
        return self._workers_seen

    @property
    def n_slots(self) -> int:
        """Trials that may be in flight at once: the cluster's worker threads (1 without Dask)."""
        return max(1, sum(int(n) for n in self._workers().values())) if self.is_dask else 1

    def share(self, obj: Any) -> Any:
        """Send ``obj`` to the cluster once, as a task that returns it; elsewhere return it unchanged.

        A task (not ``scatter``) so that the data is recomputed when the worker holding it dies.
        """
        if not self.is_dask:
            return obj
        return self.executor.submit(_identity, obj, key=f"trial-inputs-{time.time_ns()}")

    def _least_busy_worker(self) -> str | None:
        """The worker address with the most free threads for our trials (None when none is known).

        Trials are placed explicitly: left to itself, Dask's data locality sends every trial to the one
        worker that holds the shared inputs, and ``n_jobs`` workers would run the trials one at a time.
        """
        workers = self._workers()
        if not workers:
            return None
        busy = dict.fromkeys(workers, 0)
        for w in self._placed.values():
            if w in busy:
                busy[w] += 1
        return min(sorted(workers), key=lambda w: busy[w] - int(workers[w]))

    def submit(self, tag: Any, fn: Callable[..., Any], *args: Any) -> None:
        """Run ``fn(*args)`` as the trial ``tag``: a Dask task on the least busy worker, or at once here."""
        if self.is_dask:
            worker = self._least_busy_worker()
            placement = {} if worker is None else {"workers": [worker], "allow_other_workers": True}
            fut = self.executor.submit(fn, *args, key=f"trial-{tag}-{time.time_ns()}", **placement)
            self._pending[fut] = tag
            self._placed[fut] = worker
        else:
            self._ready.append((tag, fn(*args)))

    def __len__(self) -> int:
        return len(self._pending) + len(self._ready)

    def next_done(self, failed: Callable[[Any, BaseException], Any] | None = None) -> tuple[Any, Any]:
        """Block until a trial finishes; return ``(tag, result)``.

        Args:
            failed (callable, None): ``failed(tag, exc)`` gives the result of a task that Dask itself could
                not finish (its workers kept dying); None: the error is raised.

        Raises:
            Exception: the task's error, when ``failed`` is None.
        """
        if self._ready:
            return self._ready.popleft()
        from distributed import wait

        done, _ = wait(list(self._pending), return_when="FIRST_COMPLETED")
        fut = next(iter(done))
        tag = self._pending.pop(fut)
        self._placed.pop(fut, None)
        try:
            return tag, fut.result()
        except Exception as exc:
            if failed is None:
                raise
            return tag, failed(tag, exc)
