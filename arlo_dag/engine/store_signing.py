"""Signed manifests: who may write entries that the store will read.

A pickle executes code when it is read, so an entry is only as trustworthy as whoever could write
it.  Every manifest carries an HMAC-SHA256 over its canonical JSON (the entry's key, each file's
size, sha256 and format, the meta), and an entry whose HMAC is missing or does not verify is never
read: the store treats it as missing, warns naming it, and the stage is recomputed and its entry
overwritten.  The secret protects integrity, not confidentiality: entries stay readable by anyone
who can read the store.

**Signed by default**, as Jupyter trusts notebooks: the secret comes from, in order, the ``secret=``
argument of :class:`~arlo_dag.engine.cache.Store`, the environment variable ``ARLO_DAG_CACHE_SECRET``,
the file named by ``ARLO_DAG_CACHE_KEY_FILE`` (its bytes, trailing whitespace stripped), else the
per-user key file :func:`default_key_file` (``$XDG_CONFIG_HOME/arlo_dag/cache.key``, by default
``~/.config/arlo_dag/cache.key``), created with 32 random bytes and permissions 0600 on first use.  A
team that shares a folder or bucket shares a key file on purpose (``python -m arlo_dag cache init
--shared PATH`` writes one: :func:`create_key_file`); ``Store(..., trust_unsigned=True)`` (the CLI's
``--trust-unsigned-store``) reads entries whatever signed them.  A variable that is set but empty is an
error, never "no signing".
"""

import hashlib
import hmac
import json
import os
import secrets
import stat
import warnings
from typing import Any

from arlo_dag.core.errors import CacheError
from arlo_dag.core.session import current_session

__all__ = ["SECRET_ENV", "KEY_FILE_ENV", "TRUST_UNSIGNED_ENV", "UntrustedEntryWarning", "KeyFileWarning", "resolve_secret",
           "sign_manifest", "verify_manifest", "why_untrusted", "default_key_file", "create_key_file"]

SECRET_ENV = "ARLO_DAG_CACHE_SECRET"
KEY_FILE_ENV = "ARLO_DAG_CACHE_KEY_FILE"
TRUST_UNSIGNED_ENV = "ARLO_DAG_TRUST_UNSIGNED_STORE"  # set to 1 by the CLI's --trust-unsigned-store
_FIELD = "hmac"
_MODES_CHECKED = current_session().memo("engine.store_signing.modes_checked")  # (key file, mode) this process has looked at: process state the hasher skips


class KeyFileWarning(UserWarning):
    """A key file that others than its owner (and, for a shared one, its group) can read or write."""


def _check_mode(path: str, private: bool) -> None:
    """Warn once per process when the key file ``path`` is open to others: any group or other bit for a
    private key, group write or any other bit for a shared one (a key file others can read lets them sign
    entries that you will read)."""
    if os.name != "posix":
        return
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        return
    if (path, mode) in _MODES_CHECKED:
        return
    _MODES_CHECKED[(path, mode)] = True
    if mode & (0o077 if private else 0o027):
        warnings.warn(f"The cache key file {path!r} has mode {mode:o}: others can read or change it, and so sign "
                      f"entries your runs will read. `chmod {'600' if private else '640'} {path}`.",
                      KeyFileWarning, stacklevel=4)


def default_key_file() -> str:
    """The per-user key file: ``$XDG_CONFIG_HOME/arlo_dag/cache.key`` (default ``~/.config/...``)."""
    config = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    return os.path.join(config, "arlo_dag", "cache.key")


def create_key_file(path: str, shared: bool = False) -> bool:
    """Create the key file ``path`` with a new random key, unless it exists; return whether it was created.

    Args:
        path (str): the file (its folder is created, 0700 for a private key).
        shared (bool, False): a key a team shares: readable by the file's group (0640); else 0600.

    Raises:
        CacheError: the file cannot be created (naming it and what to do instead).
    """
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, mode=0o750 if shared else 0o700, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o640 if shared else 0o600)
    except FileExistsError:
        return False
    except OSError as exc:
        raise CacheError(f"Cannot create the cache key file {path!r} ({exc}): set ${KEY_FILE_ENV} to a readable key "
                         f"file, or ${SECRET_ENV} to a secret.") from exc
    with os.fdopen(fd, "wb") as fh:
        fh.write(secrets.token_hex(32).encode() + b"\n")
        fh.flush()
        os.fsync(fh.fileno())
    return True


def _read_key_file(path: str, named_by: str) -> bytes:
    try:
        with open(path, "rb") as fh:
            secret = fh.read().rstrip()
    except OSError as exc:
        raise CacheError(f"Cannot read the cache key file {path!r} {named_by}: {exc}") from exc
    if not secret:
        raise CacheError(f"The cache key file {path!r} {named_by} is empty.")
    return secret


class UntrustedEntryWarning(UserWarning):
    """A store entry was not signed with the store's key: it is not read, and its stage is recomputed."""


def resolve_secret(secret: str | bytes | None = None) -> bytes:
    """The signing secret as bytes (see the module docstring for where it comes from).

    Args:
        secret (str | bytes | None, None): an explicit secret; None reads ``$ARLO_DAG_CACHE_SECRET``,
            then the file named by ``$ARLO_DAG_CACHE_KEY_FILE``, then the per-user key file (created
            on first use).

    Raises:
        CacheError: when the secret is empty, ``$ARLO_DAG_CACHE_SECRET`` or ``$ARLO_DAG_CACHE_KEY_FILE`` is
            set but empty, or a key file cannot be read, is empty or cannot be created (a configured
            secret that silently fell back to unsigned entries would defeat it).
    """
    if secret is None:
        if SECRET_ENV in os.environ:
            secret = os.environ[SECRET_ENV]
            if not secret.strip():
                raise CacheError(f"${SECRET_ENV} is set but empty: an empty secret would sign nothing. Unset it to "
                                 f"sign with your per-user key file ({default_key_file()}), or set it to a secret.")
        elif KEY_FILE_ENV in os.environ:
            path = os.environ[KEY_FILE_ENV]
            if not path.strip():
                raise CacheError(f"${KEY_FILE_ENV} is set but empty: unset it to use your per-user key file "
                                 f"({default_key_file()}), or name a key file.")
            secret = _read_key_file(path, f"named by ${KEY_FILE_ENV}")
            _check_mode(path, private=False)
        else:
            path = default_key_file()
            create_key_file(path)
            secret = _read_key_file(path, "(your per-user cache key)")
            _check_mode(path, private=True)
    if isinstance(secret, str):
        secret = secret.encode()
    if not isinstance(secret, bytes) or not secret:
        raise CacheError(f"Store: 'secret' must be a non-empty str or bytes, got {type(secret).__name__}.")
    return secret


def _digest(manifest: dict[str, Any], secret: bytes) -> str:
    body = {k: v for k, v in manifest.items() if k != _FIELD}
    payload = json.dumps(body, sort_keys=True, separators=(",", ":")).encode()
    return hmac.new(secret, payload, hashlib.sha256).hexdigest()


def sign_manifest(manifest: dict[str, Any], secret: bytes | None) -> dict[str, Any]:
    """Return ``manifest`` with its HMAC under ``secret`` added (a copy); unchanged when ``secret`` is None."""
    if secret is None:
        return manifest
    return {**manifest, _FIELD: _digest(manifest, secret)}


def why_untrusted(manifest: dict[str, Any], key: str, secret: bytes | None) -> str | None:
    """None when ``manifest`` may be trusted for ``key``, else why not: ``'it names another key'``,
    ``'it is unsigned'`` or ``'it is signed with another key'`` (HMACs compared in constant time).
    ``secret`` None trusts every manifest that names ``key``."""
    if manifest.get("key") != key:
        return "it names another key"
    if secret is None:
        return None
    mac = manifest.get(_FIELD)
    if not isinstance(mac, str):
        return "it is unsigned"
    return None if hmac.compare_digest(mac, _digest(manifest, secret)) else "it is signed with another key"


def verify_manifest(manifest: dict[str, Any], key: str, secret: bytes | None) -> bool:
    """True when ``manifest`` may be trusted for ``key`` (:func:`why_untrusted` finds nothing)."""
    return why_untrusted(manifest, key, secret) is None
