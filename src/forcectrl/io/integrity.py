"""The integrity rule of every folder the tool generates and later reads back.

A generated folder (``generated/<robot>/``, a board export) has a ``manifest.json`` that
lists the sha256 of every other file of the folder (``files``). The manifest itself is
covered by :data:`FIELD`: the sha256 of its own canonical JSON (keys sorted, no spaces,
ASCII) without that field. A reader that checks the seal and then every listed file knows
that nothing in the folder changed since it was written: a one-bit edit of a symbol name or
of the gravity in the manifest is found as surely as a damaged library.

This is a check against damage and against mixing up files, not a signature: whoever can
write the folder can also recompute the hashes.

Examples
--------
>>> m = seal({"robot": "smart3", "n": 3})
>>> m["manifest_sha256"][:12], check_seal(m)
('82bf156509d5', True)
>>> m["n"] = 4
>>> check_seal(m)
False
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

__all__ = ["FIELD", "check_seal", "digest", "seal"]

#: the manifest field that holds the manifest's own sha256
FIELD = "manifest_sha256"


def digest(manifest: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of ``manifest`` without :data:`FIELD`."""
    body = {k: v for k, v in manifest.items() if k != FIELD}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def seal(manifest: dict[str, Any]) -> dict[str, Any]:
    """``manifest`` with :data:`FIELD` set to its :func:`digest` (a new dict)."""
    return {**manifest, FIELD: digest(manifest)}


def check_seal(manifest: Any) -> bool:
    """Whether ``manifest`` is a mapping whose :data:`FIELD` is its :func:`digest`."""
    if not isinstance(manifest, dict) or not isinstance(manifest.get(FIELD), str):
        return False
    try:
        return manifest[FIELD] == digest(manifest)
    except (TypeError, ValueError):  # not JSON data (NaN, odd keys)
        return False
