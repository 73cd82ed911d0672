"""What a store reads: only entries signed with its key, and warnings that name who could have written
the others.

:func:`admit` is the store's gate before any file of an entry is read: a manifest that does not verify
(:func:`arlo_dag.engine.store_signing.why_untrusted`) is refused unless the store trusts unsigned
entries (``Store(..., trust_unsigned=True)``, the CLI's ``--trust-unsigned-store``).  A refused entry is
warned about once per process (an :class:`UntrustedEntryWarning` naming the entry, its stage as its
manifest claims it, why it is refused and who could have written it: the owner of its manifest file on
a local disk, anyone with write access to the bucket elsewhere) and counted (:func:`refused`), so that
a run's summary says how many it recomputed.

:func:`check_folder` warns once per process about a local store folder that others can write (group-
or world-writable, or owned by another user): a place where entries can be planted.
"""

import os
import stat
import warnings
from typing import TYPE_CHECKING, Any

from arlo_dag.core.session import current_session
from arlo_dag.engine.store_signing import KEY_FILE_ENV, UntrustedEntryWarning, why_untrusted

if TYPE_CHECKING:
    from arlo_dag.engine.cache import Store

__all__ = ["UntrustedStoreWarning", "admit", "check_folder", "refused", "was_refused", "owner_name", "REFUSED_NOTE"]

REFUSED_NOTE = "its stored entry was not trusted (unsigned or signed with another key), so it was recomputed"

# process state, never part of a key: the keys refused (a set per store root) and the folders checked
_REFUSED = current_session().memo("engine.store_trust.refused", kind="state")
_CHECKED = current_session().memo("engine.store_trust.checked")


class UntrustedStoreWarning(UserWarning):
    """A store folder that others can write: entries may be planted in it."""


def owner_name(uid: int) -> str:
    """``'name (uid N)'`` of a user id (the id alone where it has no name here)."""
    try:
        import pwd

        return f"{pwd.getpwuid(uid).pw_name!r} (uid {uid})"
    except (ImportError, KeyError):
        return f"uid {uid}"


def _writer(store: "Store", key: str) -> str:
    """Who could have written the entry of ``key``."""
    if not store.is_local:
        return f"anyone with write access to {store.root!r}"
    try:
        uid = os.stat(f"{store._entry_dir(key)}/manifest.json").st_uid
    except OSError:
        return "unknown (its manifest is gone)"
    mine = " (you)" if hasattr(os, "geteuid") and uid == os.geteuid() else ""
    return f"its manifest file is owned by {owner_name(uid)}{mine}"


def admit(store: "Store", key: str, manifest: dict[str, Any], warn: bool = False) -> bool:
    """True when the store may read the entry of ``key`` whose (well-formed) ``manifest`` was read.

    Args:
        store (Store): the store.
        key (str): the entry's key.
        manifest (dict): its manifest.
        warn (bool, False): warn about (and count) a refused entry: a read, not a listing.
    """
    reason = why_untrusted(manifest, key, store._secret)
    if reason is None or (store.trust_unsigned and reason != "it names another key"):
        return True
    if warn:
        seen = _REFUSED.setdefault(store.base, set())
        if key not in seen:
            seen.add(key)
            stage = str((manifest.get("meta") or {}).get("stage", "?"))[:80]
            warnings.warn(
                f"Cache entry {key} (stage {stage!r}, as its manifest says) in {store.root!r} is not trusted: "
                f"{reason}; {_writer(store, key)}. It is not read (never unpickled) and its stage will be "
                f"recomputed. To share a store on purpose, share a key file (`python -m arlo_dag cache init "
                f"--shared PATH`, then ${KEY_FILE_ENV}=PATH for everyone), or pass --trust-unsigned-store.",
                UntrustedEntryWarning, stacklevel=4)
    return False


def refused(store: "Store | None" = None) -> int:
    """How many distinct entries this process refused to read (from ``store``, a Store; None: from any)."""
    if store is not None:
        return len(_REFUSED.get(store.base, ()))
    return sum(len(keys) for keys in _REFUSED.values())


def was_refused(store: "Store", key: str) -> bool:
    """True when this process refused to read the entry of ``key`` from ``store``."""
    return key in _REFUSED.get(store.base, ())


def check_folder(store: "Store") -> None:
    """Warn (once per process and folder) when the folder of a local ``store`` can be written by others:
    group- or world-writable (without the sticky bit of a shared ``/tmp``), or owned by another user.
    A folder that does not exist yet, or a store elsewhere (S3...), is not checked."""
    if not store.is_local or store.base in _CHECKED or not hasattr(os, "geteuid"):
        return
    _CHECKED[store.base] = True
    try:
        st = os.stat(store.base)
    except OSError:
        return
    problems = []
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not st.st_mode & stat.S_ISVTX:
        who = "its group and others" if st.st_mode & stat.S_IWOTH and st.st_mode & stat.S_IWGRP else (
            "others" if st.st_mode & stat.S_IWOTH else "its group")
        problems.append(f"it is writable by {who} (mode {stat.S_IMODE(st.st_mode):o})")
    if st.st_uid != os.geteuid():
        problems.append(f"it is owned by {owner_name(st.st_uid)}")
    if not problems:
        return
    what = ("entries others write there are read anyway (trust_unsigned)" if store.trust_unsigned else
            "entries not signed with your key are refused and recomputed")
    warnings.warn(f"The cache store folder {store.base!r}: {' and '.join(problems)}, so others can plant entries "
                  f"in it; {what}.", UntrustedStoreWarning, stacklevel=4)
