"""Reading untrusted YAML (robot specs, scenarios) with bounded cost and clear refusals.

:func:`load_yaml` is PyYAML's safe loader with these limits, so that every document gets an
answer quickly and in bounded memory:

* at most :data:`MAX_BYTES` bytes of strict UTF-8 text;
* no aliases (``*name``): a small document with nested aliases ("billion laughs") would
  otherwise expand to gigabytes;
* at most :data:`MAX_DEPTH` levels of nesting;
* no duplicate mapping keys (PyYAML keeps the last silently), and only scalar keys;
* no Python or other application tags (the safe loader's rule).

:func:`show` quotes a value for an error message, cut to a short length.

Examples
--------
>>> load_yaml("a: 1\\nb: [2, 3]\\n")
{'a': 1, 'b': [2, 3]}
>>> load_yaml("a: &x [1]\\nb: *x\\n")
Traceback (most recent call last):
...
forcectrl.io.safeyaml.YamlError: aliases (*name) are not allowed (line 2)
>>> show("x" * 500)[-30:]
'xxxxx... (502 characters long)'

"""

from __future__ import annotations

import os
from typing import Any

import yaml

from forcectrl.io.errors import InputError
from forcectrl.io.safeio import FileRefused, read_bounded

__all__ = ["MAX_BYTES", "MAX_DEPTH", "YamlError", "load_yaml", "read_limited", "show"]

#: largest document accepted, bytes
MAX_BYTES = 1 << 20
#: deepest nesting of mappings and lists accepted
MAX_DEPTH = 32
_SHOW = 80


class YamlError(InputError):
    """A document that is not acceptable YAML; the message says why (and where)."""


def show(value: Any, limit: int = _SHOW) -> str:
    """``repr(value)`` cut to ``limit`` characters (with the full length said)."""
    try:
        text = repr(value)
    except Exception:
        text = f"<{type(value).__name__}>"
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters long)"


class _Loader(yaml.SafeLoader):
    """SafeLoader without aliases, with bounded depth and unique scalar keys."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise YamlError(f"aliases (*name) are not allowed (line {event.start_mark.line + 1})")
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise YamlError(f"nested deeper than {MAX_DEPTH} levels (line {mark.line + 1})")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        if not isinstance(key_node, yaml.ScalarNode):
            raise YamlError(f"mapping keys must be plain values, not a "
                            f"{'list' if isinstance(key_node, yaml.SequenceNode) else 'mapping'}"
                            f" (line {key_node.start_mark.line + 1})")
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise YamlError(f"duplicate key {show(key)} (line {key_node.start_mark.line + 1})")
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_yaml(text: str | bytes) -> Any:
    """Parse one YAML document within the limits of the module docstring.

    Raises
    ------
    YamlError
        With the reason (and the line, where there is one).
    """
    if isinstance(text, bytes | bytearray):
        if len(text) > MAX_BYTES:
            raise YamlError(f"the file has {len(text)} bytes; at most {MAX_BYTES} are read")
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise YamlError(f"not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    elif len(text) > MAX_BYTES:
        raise YamlError(f"the document has {len(text)} characters; at most {MAX_BYTES} "
                        f"are read")
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise YamlError(f"not UTF-8 text (character {exc.start}: {exc.reason})") from None
    try:
        return yaml.load(text, Loader=_Loader)
    except YamlError:
        raise
    except yaml.YAMLError as exc:
        raise YamlError(f"invalid YAML: {show(str(exc), 400)}") from None
    except RecursionError:
        raise YamlError(f"nested too deeply (at most {MAX_DEPTH} levels)") from None
    except (ValueError, OverflowError, TypeError) as exc:  # e.g. timestamps out of range
        raise YamlError(f"invalid YAML value: {show(str(exc), 200)}") from None


def read_limited(path: str | os.PathLike, limit: int = MAX_BYTES) -> bytes:
    """The bytes of a regular file of at most ``limit`` (:data:`MAX_BYTES`) bytes
    (:func:`forcectrl.io.safeio.read_bounded`: a FIFO or a device is refused, never waited on).

    Raises
    ------
    OSError
        If it cannot be read.
    YamlError
        If it is not a regular file or is larger.
    """
    try:
        return read_bounded(path, limit)
    except FileRefused as exc:
        raise YamlError(exc.strerror) from None
