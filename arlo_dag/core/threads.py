"""One torch thread: the small default networks run about twice as fast with it, and a Dask worker
running a trial must not oversubscribe its core."""

import contextlib
import importlib.abc
import importlib.machinery
import sys
import types
from collections.abc import Iterator, Sequence
from typing import Any

__all__ = ["use_one_torch_thread", "one_torch_thread"]


def _set_one_thread(torch: Any) -> None:
    torch.set_num_threads(1)


class _OneThreadOnImport(importlib.abc.MetaPathFinder):
    """Finds nothing itself: when ``torch`` is first imported, wraps its loader so that the module,
    once executed, is set to one thread (so asking for one thread does not import torch)."""

    def find_spec(self, name: str, path: Sequence[str] | None = None,
                  target: types.ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        if name != "torch":
            return None
        sys.meta_path.remove(self)  # once: torch is being imported now
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        loader_exec = spec.loader.exec_module

        def exec_module(module: types.ModuleType) -> None:
            loader_exec(module)
            _set_one_thread(module)

        spec.loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


_HOOK = _OneThreadOnImport()


def use_one_torch_thread() -> None:
    """Set torch to one intra-op thread for the rest of this process (a worker's setting).

    Torch is not imported for it: when it is loaded already it is set now, otherwise when (and if) it
    is first imported.  Does nothing more when torch is not installed.
    """
    torch = sys.modules.get("torch")
    if torch is not None:
        _set_one_thread(torch)
    elif _HOOK not in sys.meta_path:
        sys.meta_path.insert(0, _HOOK)


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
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
