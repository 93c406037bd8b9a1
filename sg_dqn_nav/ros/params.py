"""Declared, described and validated node parameters (the ros2/demos pattern, in one place).

Each node lists its parameters as :class:`Param` rows; :func:`declare_params` registers an
on-set callback that checks every value (so a bad ``-p`` override or YAML value is refused with a
reason), declares the parameters read-only with their descriptions, and returns their values.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    description: str
    check: Callable[[Any], str | None] | None = None
    """Returns None if the value is fine, else the reason it is not."""


def params_from(cls: type, required: dict[str, str] | None = None) -> tuple[Param, ...]:
    """The ROS parameters of a settings dataclass (``sg_dqn_nav.schema``): one per field, its default, its
    docstring as the description, and the class's own check (a value the class refuses is refused).

    :param required: {name: hint} for string parameters that have no usable default ('' is refused with the hint).
    """
    from ..schema import check_value, knobs

    required = required or {}

    def check_for(name: str) -> Callable[[Any], str | None]:
        def check(value) -> str | None:
            if name in required and not value:
                return f"is required: {required[name]}"
            reason = check_value(cls, name, list(value) if isinstance(value, tuple) else value)
            return None if reason is None else reason.removeprefix(f"{name} ")
        return check

    return tuple(Param(name, list(default) if isinstance(default, tuple) else default, doc, check_for(name))
                 for name, default, doc in knobs(cls))


def declare_params(node: Node, params: Sequence[Param]) -> SimpleNamespace:
    """Declare ``params`` on ``node`` (read-only, validated) and return their values by name."""
    checks = {p.name: p.check for p in params if p.check is not None}

    def on_set(parameters) -> SetParametersResult:
        for parameter in parameters:
            check = checks.get(parameter.name)
            reason = check(parameter.value) if check is not None else None
            if reason is not None:
                return SetParametersResult(successful=False, reason=f"parameter {parameter.name!r} {reason}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    for p in params:
        node.declare_parameter(p.name, p.default, ParameterDescriptor(description=p.description, read_only=True))
    return SimpleNamespace(**{p.name: node.get_parameter(p.name).value for p in params})


def declare_params_or_destroy(node: Node, params: Sequence[Param]) -> SimpleNamespace:
    """:func:`declare_params`, destroying ``node`` before re-raising if a value is refused (a node
    that fails in its constructor is never destroyed otherwise, and its DDS participant would leave
    stale shared-memory segments behind)."""
    try:
        return declare_params(node, params)
    except Exception:
        node.destroy_node()
        raise
