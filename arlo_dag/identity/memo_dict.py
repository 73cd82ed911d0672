"""The memo dict the hasher skips: :class:`arlo_dag.core.session.MemoDict`, under its older address."""

from arlo_dag.core.session import MemoDict

__all__ = ["MemoDict"]
