"""Passwords in URIs masked wherever mcq prints or stores them.

A store or storage URI may carry a password (``postgresql+psycopg2://mcq:PW@host/db``,
``http://user:PW@server``). mcq writes URIs into run params, tags, the config artifact, its
log lines and error lines; each goes through :func:`masked` first, which keeps the URI
readable (scheme, user, host, database) and replaces the password with ``***``, as
SQLAlchemy's ``render_as_string(hide_password=True)`` does.
"""

from __future__ import annotations

import re

__all__ = ["MASK", "masked"]

MASK = "***"

_USERINFO = re.compile(r"(?P<head>[A-Za-z][A-Za-z0-9+.\-]*\\?://[^/\s:@\\]*)(?P<sep>\\?:)(?P<password>[^/\s@]*)@")
r"""``scheme://user:password@``, also as Hydra writes an override (``scheme\://user\:password@``)."""


def masked(text: str) -> str:
    """``text`` with the password of every ``scheme://user:password@`` in it replaced by ``***``."""
    return _USERINFO.sub(lambda m: f"{m['head']}{m['sep']}{MASK}@", text)
