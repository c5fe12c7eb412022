"""Bearer tokens: random, shown once, stored as SHA-256 hashes only."""

from __future__ import annotations

import hashlib
import secrets

#: Prefix that makes a leaked token recognisable in logs and secret scanners.
TOKEN_PREFIX = "phirl_"


def new_token() -> str:
    """A fresh random token (192 bits)."""
    return TOKEN_PREFIX + secrets.token_urlsafe(24)


def hash_token(token: str) -> str:
    """The stored form of a token. Tokens are random, so a plain hash suffices (no salt or KDF)."""
    return hashlib.sha256(token.encode()).hexdigest()
