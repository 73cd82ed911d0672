"""Real Dask processes for tests: a `dask scheduler` and two one-thread `dask worker` processes on 127.0.0.1."""

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository
DASK = shutil.which("dask") or os.path.join(os.path.dirname(sys.executable), "dask")


@contextlib.contextmanager
def running_cluster(folder):
    """`dask scheduler` and two one-thread `dask worker` processes (w1, w2) on 127.0.0.1, killed on exit.

    Yields:
        (address, procs): the scheduler's address and the processes by name ("scheduler", "w1", "w2").
    """
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""), "OMP_NUM_THREADS": "1"}
    sched_file = str(folder / "scheduler.json")
    procs = {"scheduler": subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                            "--no-dashboard", "--scheduler-file", sched_file], env=env, cwd=ROOT,
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)}
    try:
        address, deadline = None, time.time() + 60
        while address is None and time.time() < deadline:
            try:
                address = json.load(open(sched_file))["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        for name in ("w1", "w2"):
            procs[name] = subprocess.Popen([DASK, "worker", "--scheduler-file", sched_file, "--nthreads", "1",
                                            "--no-nanny", "--name", name, "--no-dashboard", "--host", "127.0.0.1"],
                                           env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        yield address, procs
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
            p.wait()
