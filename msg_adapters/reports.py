"""Simulator reports (per step, per episode) <-> diagnostic_msgs/DiagnosticArray.

**Why DiagnosticArray** (not std_msgs/String with JSON): it is a common_interfaces type with a
``std_msgs/Header`` (the recorder files each report by its sim-time stamp, like every other
message), a severity ``level`` that rqt_robot_monitor already shows (success OK, timeout WARN,
collision ERROR), and typed-by-convention key/value pairs that ``ros2 topic echo`` prints readably.

Each message holds exactly one DiagnosticStatus: ``name`` = :attr:`StepReport.NAME` or
:attr:`EpisodeReport.NAME`, ``message`` = the outcome, ``hardware_id`` = ``crowd_sim``, and one
KeyValue per dataclass field. Floats are written with ``repr`` (shortest round-trip form), so a
reward read back from a bag is the exact float64 the simulator computed: the bag metrics
reproduce the simulator's own numbers bit for bit.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, TypeVar

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .stamps import ns_to_time

HARDWARE_ID = "crowd_sim"
LEVELS = {"running": DiagnosticStatus.OK, "success": DiagnosticStatus.OK,
          "timeout": DiagnosticStatus.WARN, "collision": DiagnosticStatus.ERROR}
OUTCOMES = ("running", "success", "collision", "timeout")


@dataclass(frozen=True)
class StepReport:
    """One simulator step (the transition into the state stamped with the same time)."""

    NAME = "crowd_sim/step"

    scenario: str
    phase: str
    case_id: int
    step: int
    """1-based index of the step within the episode."""
    time: float
    """Episode time after the step, s."""
    reward: float
    min_separation: float
    """Closest approach to any human over the step minus both radii, m (inf without humans)."""
    discomfort: bool
    """A non-terminal step with min separation below the discomfort distance."""
    outcome: str
    """'running' or the terminal outcome."""


@dataclass(frozen=True)
class EpisodeReport:
    """One finished episode: what :func:`crowd_sim_node.metrics.compute_metrics` needs besides the
    per-step rewards, and the sim-time range [start_ns, end_ns] of its messages."""

    NAME = "crowd_sim/episode"

    scenario: str
    phase: str
    case_id: int
    episode: int
    """0-based index of the episode in the simulator's run."""
    outcome: str
    """'success', 'collision' or 'timeout'."""
    time: float
    """End time, s."""
    steps: int
    discomfort_steps: int
    total_reward: float
    """Undiscounted sum of the step rewards (a checksum for readers)."""
    start_ns: int
    """Stamp of the episode's first state (and of its goal)."""
    end_ns: int
    """Stamp of its terminal state and of this report."""
    time_limit: float
    time_step: float
    v_pref: float


Report = TypeVar("Report", StepReport, EpisodeReport)


def _encode(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _decode(text: str, kind: str, key: str) -> Any:
    try:
        if kind == "bool":
            if text not in ("true", "false"):
                raise ValueError(text)
            return text == "true"
        if kind == "int":
            return int(text)
        if kind == "float":
            return float(text)
    except ValueError:
        raise ValueError(f"report value {key}={text!r} is not a valid {kind}") from None
    return text


def report_status(report: StepReport | EpisodeReport) -> tuple[bytes, str, str, str, list[tuple[str, str]]]:
    """The one DiagnosticStatus a report is sent as: (level, name, message, hardware_id, [(key, value)]).

    Raises ValueError for an unknown outcome."""
    if report.outcome not in OUTCOMES:
        raise ValueError(f"outcome must be one of {OUTCOMES}, got {report.outcome!r}")
    return (LEVELS[report.outcome], report.NAME, report.outcome, HARDWARE_ID,
            [(f.name, _encode(getattr(report, f.name))) for f in dataclasses.fields(report)])


def to_diagnostic_array(report: StepReport | EpisodeReport, stamp_ns: int) -> DiagnosticArray:
    """A report -> DiagnosticArray with one status, stamped ``stamp_ns`` (sim time)."""
    level, name, message, hardware_id, values = report_status(report)
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id)
    status.values = [KeyValue(key=key, value=value) for key, value in values]
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.status = [status]
    return msg


def from_diagnostic_array(msg, cls: type[Report]) -> Report:
    """DiagnosticArray (rclpy or rosbags) -> ``cls`` (StepReport or EpisodeReport).

    Raises ValueError if the message is not such a report or a value is missing or malformed.
    """
    matching = [s for s in msg.status if s.name == cls.NAME]
    if len(matching) != 1:
        names = [s.name for s in msg.status]
        raise ValueError(f"expected one DiagnosticStatus named {cls.NAME!r}, got {names}")
    values = {kv.key: kv.value for kv in matching[0].values}
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in values:
            raise ValueError(f"{cls.NAME} report lacks key {f.name!r}")
        kind = f.type if isinstance(f.type, str) else f.type.__name__
        kwargs[f.name] = _decode(values[f.name], kind, f.name)
    report = cls(**kwargs)
    if report.outcome not in OUTCOMES:
        raise ValueError(f"{cls.NAME} report has unknown outcome {report.outcome!r}")
    if isinstance(report, StepReport) and math.isnan(report.reward):
        raise ValueError(f"{cls.NAME} report has a NaN reward")
    return report


def status_to_diagnostic_array(name: str, message: str, values: dict[str, Any], stamp_ns: int,
                               level: bytes = DiagnosticStatus.OK, hardware_id: str = "") -> DiagnosticArray:
    """A free-form status (e.g. the planner's ``planner/info``) -> DiagnosticArray with one status."""
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id)
    status.values = [KeyValue(key=str(k), value=_encode(v)) for k, v in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.status = [status]
    return msg


def diagnostic_values(msg, name: str) -> dict[str, str]:
    """The key/value pairs of the status called ``name`` in a DiagnosticArray (ValueError if absent)."""
    for status in msg.status:
        if status.name == name:
            return {kv.key: kv.value for kv in status.values}
    raise ValueError(f"no DiagnosticStatus named {name!r} (have {[s.name for s in msg.status]})")
