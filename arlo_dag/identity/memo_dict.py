"""The memo dict the hasher skips (in a module of its own, so the modules the hasher uses can hold one)."""

__all__ = ["MemoDict"]


class MemoDict(dict):
    """A dict used as a memo cache at module level: the hasher skips its contents.

    Use it only for caches whose contents never change a result (memoised signatures, factors...).
    """
