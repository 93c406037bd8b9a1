"""A fast YAML emitter for the documents rosbags writes into each bag (metadata.yaml, offered QoS).

rosbags 0.11 dumps a bag's ``metadata.yaml`` (twice: the file and a copy inside the ``.mcap``) and every
connection's offered QoS with ``ruamel.yaml``; ruamel's representer is pure Python and was about a third of
the recorder's CPU in lockstep (docs/results.md), 8-16 ms of a 10-18 ms bag. These documents are small trees
of dicts, lists, ints, bools, None and ASCII strings, for which block-style YAML is a few lines of code:
:class:`BlockYaml` writes that subset, with the keys sorted as ruamel does and every string double-quoted
(JSON escapes are valid YAML escapes, so no string can turn into a number, a bool or a null on reading), and
hands anything else (floats, non-ASCII text, other types) to ruamel unchanged; keys that are identifiers
(and not a YAML bool or null word) stay plain, as ruamel writes them. A test checks that both
emitters' documents load to the same tree with PyYAML, ruamel and rosbags' reader.

:func:`fast_rosbags_yaml` swaps it in for rosbags' writer while a bag is written; the recorder's
``fast_bag_yaml`` parameter (default true) turns it off.
"""
from __future__ import annotations

import json
import re
from contextlib import contextmanager
from typing import Any, Iterator, TextIO


class _NotPlain(Exception):
    """The document holds something this emitter does not write: ruamel writes it."""


def _scalar(value: Any) -> str:
    if value is None:
        return "null"
    if value is True:
        return "true"
    if value is False:
        return "false"
    if type(value) is int:
        return str(value)
    if type(value) is str and all(" " <= ch <= "~" for ch in value):
        return json.dumps(value)  # printable ASCII: JSON's escapes are YAML's
    raise _NotPlain(repr(value)[:40])


_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_SPECIAL_WORDS = {"true", "false", "null", "yes", "no", "on", "off", "y", "n"}  # YAML 1.1 / 1.2 bools, null


def _key(key: Any) -> str:
    """A key: plain if it is an identifier that no YAML version reads as a bool or null, else quoted."""
    if type(key) is str and _PLAIN_KEY.fullmatch(key) and key.lower() not in _SPECIAL_WORDS:
        return key
    return _scalar(key)


def _emit(node: Any, indent: int, out: list[str]) -> None:
    """Append the block-style lines of a non-empty dict or list at ``indent`` spaces."""
    pad = " " * indent
    if isinstance(node, dict):
        for key in sorted(node, key=_sort_key):
            value = node[key]
            if isinstance(value, (dict, list)) and value:
                out.append(f"{pad}{_key(key)}:")
                # ruamel (block style) indents a mapping's mapping by 2 and its sequence not at all
                _emit(value, indent + 2 if isinstance(value, dict) else indent, out)
            else:
                out.append(f"{pad}{_key(key)}: {_flow(value)}")
        return
    for item in node:
        if isinstance(item, (dict, list)) and item:
            lines: list[str] = []
            _emit(item, indent + 2, lines)
            out.append(f"{pad}- {lines[0][indent + 2:]}")
            out.extend(lines[1:])
        else:
            out.append(f"{pad}- {_flow(item)}")


def _sort_key(key: Any) -> str:
    if type(key) is not str:
        raise _NotPlain(f"key {key!r}")
    return key


def _flow(value: Any) -> str:
    if isinstance(value, dict):
        return "{}"
    if isinstance(value, list):
        return "[]"
    return _scalar(value)


def dump_block_yaml(data: dict | list) -> str:
    """``data`` as block-style YAML (keys sorted, strings double-quoted).

    Raises ValueError for a document outside the subset (see the module docstring)."""
    if not isinstance(data, (dict, list)) or not data:
        raise ValueError("a non-empty dict or list is the document")
    out: list[str] = []
    try:
        _emit(data, 0, out)
    except _NotPlain as exc:
        raise ValueError(f"not in the plain subset: {exc}") from None
    return "\n".join(out) + "\n"


class BlockYaml:
    """Drop-in for the part of ``ruamel.yaml.YAML(typ='safe')`` that rosbags' writer uses: the attribute
    ``default_flow_style`` and ``dump(data, stream)``. Documents outside the plain subset go to ruamel."""

    def __init__(self, typ: str = "safe") -> None:
        self.typ = typ
        self.default_flow_style = False

    def dump(self, data: Any, stream: TextIO) -> None:
        try:
            stream.write(dump_block_yaml(data))
        except ValueError:
            from ruamel.yaml import YAML

            ruamel = YAML(typ=self.typ)
            ruamel.default_flow_style = self.default_flow_style
            ruamel.dump(data, stream)


@contextmanager
def fast_rosbags_yaml(enabled: bool = True) -> Iterator[None]:
    """While inside, rosbags' bag writer emits its YAML with :class:`BlockYaml` (if ``enabled``)."""
    if not enabled:
        yield
        return
    import rosbags.rosbag2.writer as writer

    saved = writer.YAML
    writer.YAML = BlockYaml
    try:
        yield
    finally:
        writer.YAML = saved
