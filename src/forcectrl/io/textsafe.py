"""The one escaping rule for text the tool writes into C, Make and CMake files.

Names and paths that reach a generated file (a scenario's name, a robot folder's path, a
robot name) come from users. Written as they are, a name holding ``*/`` closes a C
comment and declares code in every file that includes the header, and a newline in a
Makefile comment starts a line that ``make`` runs (``$(shell ...)``). :func:`code_text`
makes any text safe in all of these places at once: every character outside
:data:`SAFE` (letters, digits, ``_ . , : + @ / -`` and the space) is written as
``%XX``, the percent-encoding of its UTF-8 bytes, as URLs do. The result has no ``*``, no
quote, backslash, ``$``, ``#``, ``?`` (trigraphs), ``%`` left unencoded, no control
character and no newline, so it is inert in a C comment, a C string literal, a Make or
CMake comment, and reads back exactly with :func:`urllib.parse.unquote`.

Examples
--------
>>> code_text("c*/ enum { X = 1 }; /*d")
'c%2A/ enum %7B X %3D 1 %7D%3B /%2Ad'
>>> code_text("runs\\n$(shell touch PWNED)")
'runs%0A%24%28shell touch PWNED%29'
>>> code_text("smart3_adaptive")
'smart3_adaptive'
"""

from __future__ import annotations

import string

__all__ = ["SAFE", "code_text"]

#: characters written as they are; everything else is percent-encoded
SAFE = frozenset(string.ascii_letters + string.digits + "_.,:+@/- ")


def code_text(text: str) -> str:
    """``text`` with every character outside :data:`SAFE` percent-encoded (UTF-8 bytes)."""
    out = []
    for ch in str(text):
        if ch in SAFE:
            out.append(ch)
        else:
            out.extend(f"%{b:02X}" for b in ch.encode("utf-8", "surrogateescape"))
    return "".join(out)
