"""Signed manifests: who may write entries that the store will unpickle.

A pickle executes code when it is read, so an entry is only as trustworthy as whoever could write
it.  When a secret is configured, every manifest carries an HMAC-SHA256 over its canonical JSON (the
entry's key, each file's size and sha256, the meta), and an entry whose HMAC is missing or does not
verify is never unpickled: the store treats it as missing, warns, and the stage is recomputed and
its entry overwritten.  The secret protects integrity, not confidentiality: entries stay readable by
anyone who can read the store.

The secret comes from, in order: the ``secret=`` argument of :class:`~arlo_dag.engine.cache.Store`, the
environment variable ``ARLO_DAG_CACHE_SECRET``, or the file named by ``ARLO_DAG_CACHE_KEY_FILE``
(its bytes, trailing whitespace stripped).
"""

import hashlib
import hmac
import json
import os

from arlo_dag.core.errors import CacheError

__all__ = ["SECRET_ENV", "KEY_FILE_ENV", "UntrustedEntryWarning", "resolve_secret", "sign_manifest",
           "verify_manifest"]

SECRET_ENV = "ARLO_DAG_CACHE_SECRET"
KEY_FILE_ENV = "ARLO_DAG_CACHE_KEY_FILE"
_FIELD = "hmac"


class UntrustedEntryWarning(UserWarning):
    """A store entry was not signed with the configured secret: it is ignored and recomputed."""


def resolve_secret(secret=None):
    """The signing secret as bytes, or None when none is configured.

    Args:
        secret (str | bytes | None, None): an explicit secret; None reads ``$ARLO_DAG_CACHE_SECRET``,
            then the file named by ``$ARLO_DAG_CACHE_KEY_FILE``.

    Raises:
        CacheError: when the secret is empty, or the key file is named but cannot be read or is empty
            (a configured secret that silently fell back to unsigned entries would defeat it).
    """
    if secret is None:
        secret = os.environ.get(SECRET_ENV) or None
        if secret is None and os.environ.get(KEY_FILE_ENV):
            path = os.environ[KEY_FILE_ENV]
            try:
                with open(path, "rb") as fh:
                    secret = fh.read().rstrip()
            except OSError as exc:
                raise CacheError(f"Cannot read the cache key file {path!r} named by ${KEY_FILE_ENV}: {exc}") from exc
            if not secret:
                raise CacheError(f"The cache key file {path!r} named by ${KEY_FILE_ENV} is empty.")
        if secret is None:
            return None
    if isinstance(secret, str):
        secret = secret.encode()
    if not isinstance(secret, bytes) or not secret:
        raise CacheError(f"Store: 'secret' must be a non-empty str or bytes, got {type(secret).__name__}.")
    return secret


def _digest(manifest, secret):
    body = {k: v for k, v in manifest.items() if k != _FIELD}
    payload = json.dumps(body, sort_keys=True, separators=(",", ":")).encode()
    return hmac.new(secret, payload, hashlib.sha256).hexdigest()


def sign_manifest(manifest, secret):
    """Return ``manifest`` with its HMAC added (a copy); unchanged when ``secret`` is None."""
    if secret is None:
        return manifest
    return {**manifest, _FIELD: _digest(manifest, secret)}


def verify_manifest(manifest, key, secret):
    """True when ``manifest`` may be trusted for ``key``.

    Without a secret every manifest whose ``key`` matches is trusted (unsigned stores, as before).
    With one, the HMAC must be present and equal (compared in constant time).
    """
    if manifest.get("key") != key:
        return False
    if secret is None:
        return True
    mac = manifest.get(_FIELD)
    return isinstance(mac, str) and hmac.compare_digest(mac, _digest(manifest, secret))
