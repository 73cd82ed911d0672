"""One torch thread: the small default networks run about twice as fast with it, and a Dask worker
running a trial must not oversubscribe its core."""

import contextlib
import sys

__all__ = ["use_one_torch_thread", "one_torch_thread"]


def use_one_torch_thread():
    """Set torch to one intra-op thread for the rest of this process (a worker's setting).

    Does nothing when torch is not installed.  Torch is imported only here, when it is needed.
    """
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(1)


@contextlib.contextmanager
def one_torch_thread():
    """Run a block of code with one torch thread, restoring the previous count after it.

    Does nothing when torch has not been imported (nothing in the block can then use it).
    """
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)
