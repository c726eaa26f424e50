"""The first start: the ``admin`` account.

With ``EXOTUNE_ADMIN_PASSWORD`` set, ``admin`` gets that password. Otherwise a
random one is generated, printed once to the console and written to
``<data_dir>/admin_password`` (mode 0600). Nothing happens when an admin exists.
"""

from __future__ import annotations

import logging
import os
import secrets
import sys
from pathlib import Path

from sqlalchemy import func, inspect, select
from sqlalchemy.exc import IntegrityError

from backend.auth import passwords, service
from backend.db import Database, UserRow
from backend.errors import Conflict
from backend.settings import Settings

log = logging.getLogger("exotune")
ADMIN = "admin"
PASSWORD_FILE = "admin_password"


class BootstrapError(Exception):
    """The configured first admin password is refused: the server does not start with it."""


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, text.encode())
    finally:
        os.close(fd)


def ensure_admin(db: Database, settings: Settings, *, announce: bool = True) -> str | None:
    """Create ``admin`` when there is no admin yet; the generated password, if one was made."""
    if "app_user" not in inspect(db.engine).get_table_names():
        log.warning("the database has no user table yet; run `exotune db upgrade`")
        return None
    with db.session() as s:
        if s.scalar(select(func.count()).select_from(UserRow).where(UserRow.role == "admin")):
            return None
        generated = None
        password = settings.admin_password
        if not password:
            password = generated = secrets.token_urlsafe(18)
        why = passwords.check_policy(password)
        if why:
            raise BootstrapError(f"EXOTUNE_ADMIN_PASSWORD is refused: {why}")
        try:
            service.create_user(ADMIN, password, "admin", db=s)
            s.flush()
        except (Conflict, IntegrityError):  # another process made it first
            return None
    if generated is not None:
        settings.ensure_data_dir()
        path = settings.data_dir / PASSWORD_FILE
        _write_private(path, generated + "\n")
        if announce:
            print(
                "\n"
                "  First start: created the administrator account\n"
                f"    user:     {ADMIN}\n"
                f"    password: {generated}\n"
                f"  (also in {path}, readable only by you; delete it once you have\n"
                "  changed the password with `exotune users reset-password admin`)\n"
                "  Sign in at the address below.\n",
                file=sys.stderr,
                flush=True,
            )
    return generated
