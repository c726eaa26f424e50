"""Password hashing with argon2id (argon2-cffi's RFC 9106 low-memory profile), and the policy.

The policy: no space, tab or line break at the start or the end (typed by mistake,
lost when pasted, and they made ``'password12 '`` a new password), at least
``MIN_LENGTH`` characters, not too repetitive, and not one of the 30,000 most
common passwords of the ``zxcvbn`` package's list (compared without case and
without surrounding whitespace). A sign-in checks the password as typed.
"""

from __future__ import annotations

from functools import lru_cache

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError, VerifyMismatchError

MIN_LENGTH = 10
_hasher = PasswordHasher()
# Verified when the user does not exist, so that both answers take as long.
_DUMMY = _hasher.hash("exotune-no-such-user")


def hash_password(password: str) -> str:
    """An argon2id hash (salt and parameters included) of ``password``."""
    return _hasher.hash(password)


def verify_password(stored: str | None, password: str) -> bool:
    """Whether ``password`` matches ``stored``; with ``stored=None`` spend the same time, say no."""
    try:
        return _hasher.verify(stored or _DUMMY, password) and stored is not None
    except (VerifyMismatchError, VerificationError, InvalidHashError):
        return False


def needs_rehash(stored: str) -> bool:
    """True when ``stored`` was made with weaker parameters than the current ones."""
    try:
        return _hasher.check_needs_rehash(stored)
    except InvalidHashError:
        return True


@lru_cache(maxsize=1)
def common_passwords() -> frozenset[str]:
    """The most common passwords (lower case), from zxcvbn's frequency list; loaded once."""
    from zxcvbn.frequency_lists import FREQUENCY_LISTS

    return frozenset(p.lower() for p in FREQUENCY_LISTS["passwords"])


def check_policy(password: str) -> str | None:
    """Why ``password`` is refused, or None."""
    if password != password.strip():
        return (
            "the password must not begin or end with a space, tab or line break "
            "(they are easily typed by mistake and lost when pasted)"
        )
    if len(password) < MIN_LENGTH:
        return f"the password must have at least {MIN_LENGTH} characters"
    if len(password) > 1024:
        return "the password must have at most 1024 characters"
    if len(set(password)) < 4:
        return "the password is too repetitive"
    if password.strip().lower() in common_passwords():
        return "the password is one of the most common passwords; choose another"
    return None
