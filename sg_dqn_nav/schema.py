"""One schema for configuration: a settings dataclass per component, whose fields are its knobs.

A field's name, default and type, and the string literal written under it (its attribute docstring), are the
knob's name, default, type and description; the class's ``__post_init__`` checks values and raises a
ValueError that says what is wrong. Everything else is generated from that one place:

- ROS parameters (name, default, description, read-only, the check): ``sg_dqn_nav.ros.params.params_from``;
- the YAML files under ``config/``: :func:`render_yaml` (``python -m sg_dqn_nav.ros.config_files --write config``
  rewrites them; a test checks them);
- command-line flags (type, default, help, the check): :func:`add_flags`;
- ``KEY=VALUE`` settings (``--set``, ``--sim``): :func:`check_value`.

Pure Python (no ROS): the core and the ROS wing share it.
"""
from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import textwrap
import typing
from typing import Any


@functools.lru_cache(maxsize=None)
def field_docs(cls: type) -> dict[str, str]:
    """{field name: its attribute docstring, whitespace folded} for a dataclass defined in a source file; a
    subclass inherits its bases' docstrings and may restate them."""
    docs: dict[str, str] = {}
    for base in reversed(cls.__mro__[1:]):
        if dataclasses.is_dataclass(base):
            docs.update(field_docs(base))
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    for node, following in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(following, ast.Expr) and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)):
            docs[node.target.id] = " ".join(following.value.value.split())
    return docs


def knobs(cls: type) -> list[tuple[str, Any, str]]:
    """(name, default, description) of every field of the settings dataclass ``cls``, in order; a field
    without a docstring is a bug in ``cls`` (ValueError)."""
    docs = field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.name not in docs:
            raise ValueError(f"{cls.__name__}.{f.name} has no docstring: every knob says what it is")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        out.append((f.name, default, docs[f.name]))
    return out


def check_value(cls: type, name: str, value: Any) -> str | None:
    """None if ``cls`` accepts ``value`` for ``name`` (with every other field at its default), else why not."""
    hints = typing.get_type_hints(cls)
    expected = hints.get(name)
    if expected in (int, float, bool, str):
        ok = isinstance(value, expected) and not (expected is int and isinstance(value, bool))
        if expected is float and isinstance(value, int) and not isinstance(value, bool):
            ok = True
        if not ok:
            article = "an" if expected.__name__[0] in "aeiou" else "a"
            return f"must be {article} {expected.__name__}, got {value!r}"
    try:
        cls(**{name: value})
    except ValueError as exc:
        return str(exc)
    return None


def add_flags(parser, cls: type, flags: dict[str, str], unset: tuple[str, ...] = (),
              default_note: dict[str, str] | None = None) -> None:
    """Add one argparse flag per field of the settings dataclass ``cls``: ``flags`` maps a field name to its
    flag (``{"width": "--planning-width"}``; the argparse dest is the flag's name). Type, default and help
    (the field's docstring and its default) come from ``cls``; a value ``cls`` refuses is an argparse error
    (exit 2) with ``cls``'s own message.

    :param unset: fields whose flag defaults to None ("not given": the caller picks the default, e.g. from a
        checkpoint on --resume); the help still states ``cls``'s default.
    :param default_note: field -> text that replaces "default <value>" in the help.
    """
    import argparse

    from crowd_sim_node.config import parse_setting

    hints = typing.get_type_hints(cls)
    described = {name: (default, doc) for name, default, doc in knobs(cls)}
    for name, flag in flags.items():
        if name not in described:
            raise ValueError(f"{cls.__name__} has no field {name!r}")
        kind = hints[name]
        if kind not in (bool, int, float, str):
            raise ValueError(f"{cls.__name__}.{name} is a {kind}: only scalar fields become flags")
        default, doc = described[name]

        def convert(text: str, name: str = name, kind: type = kind):
            try:
                value = parse_setting(kind, text)
            except ValueError as exc:
                raise argparse.ArgumentTypeError(str(exc)) from None
            why = check_value(cls, name, value)
            if why is not None:
                raise argparse.ArgumentTypeError(why)
            return value

        note = (default_note or {}).get(name, f"default {_yaml_scalar(default)}")
        doc = doc if doc.endswith((".", ")")) else doc + "."
        parser.add_argument(flag, type=convert, default=None if name in unset else default,
                            metavar=kind.__name__.upper(), help=f"{doc} {note[0].upper()}{note[1:]}.")


# Checks for __post_init__: each raises a ValueError that names the knob and says what it must be.
def require_positive(name: str, value) -> None:
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value}")


def require_non_negative(name: str, value) -> None:
    if not value >= 0:
        raise ValueError(f"{name} must be >= 0, got {value}")


def require_one_of(name: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")


def _yaml_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"' if value == "" or any(c in value for c in ":#{}[],&*?|<>=!%@`'\"") else value
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_yaml_scalar(v) for v in value) + "]"
    return repr(value)


def render_yaml(node: str, cls: type, header: str, comment_column: int = 32, width: int = 116) -> str:
    """The ROS 2 parameter file of ``node``: ``header`` (comment lines), then every knob of ``cls`` at its
    default with its description as a (wrapped) comment."""
    lines = [f"# {line}".rstrip() for line in header.strip().splitlines()]
    lines += [f"{node}:", "  ros__parameters:"]
    for name, default, doc in knobs(cls):
        entry = f"    {name}: {_yaml_scalar(default)}"
        block = isinstance(default, (list, tuple)) and len(entry) + 2 > comment_column
        if block:  # a long list: one item per line under its key
            entry = f"    {name}:"
        pad = max(comment_column, len(entry) + 2)
        wrapped = textwrap.wrap(doc, width=max(30, width - pad - 2))
        lines.append(entry.ljust(pad) + "# " + wrapped[0])
        lines += [" " * pad + "# " + rest for rest in wrapped[1:]]
        if block:
            lines += [f"      - {_yaml_scalar(item)}" for item in default]
    return "\n".join(lines) + "\n"
