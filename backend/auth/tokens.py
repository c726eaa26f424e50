"""Random secrets and their digests.

Session tokens and API keys are 256-bit random secrets, so a plain SHA-256 digest
is enough to store them (no salt or slow hash needed: nothing to brute-force) and
keeps each request's lookup cheap. The prefix tells the two kinds apart.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import secrets

SESSION_PREFIX = "exs_"
KEY_PREFIX = "exk_"


def new_secret(prefix: str) -> str:
    return prefix + secrets.token_urlsafe(32)


def digest(secret: str) -> str:
    """The hex SHA-256 of ``secret``: what the database keeps."""
    return hashlib.sha256(secret.encode("utf-8", "surrogatepass")).hexdigest()


def csrf_token(server_secret: str, session_token: str) -> str:
    """The CSRF token of a sign-in: an HMAC of its session secret (nothing to store)."""
    mac = hmac.new(server_secret.encode(), b"csrf:" + session_token.encode(), hashlib.sha256)
    return base64.urlsafe_b64encode(mac.digest()).rstrip(b"=").decode()


def same(a: str, b: str) -> bool:
    return hmac.compare_digest(a.encode(), b.encode())
