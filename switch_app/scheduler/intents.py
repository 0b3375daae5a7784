"""User intents for the online scheduler: plain data pushed from any thread (layer: scheduler).

UI callbacks only push intents; the thread that owns the simulator applies them at the next
``observe`` (STYLE rule 35).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RequestSkill:
    """Command a target skill: T_cmd becomes its prefix."""

    skill: str


@dataclass(frozen=True)
class EStop:
    """Stop: damp until ``Release`` (and the robot is stationary), then recover."""


@dataclass(frozen=True)
class Release:
    """Release a user e-stop; recovery follows once the robot is stationary."""


@dataclass(frozen=True)
class SetPlanner:
    """Switch the planner used from the next plan on (``graph`` or ``nn``)."""

    name: str


Intent = RequestSkill | EStop | Release | SetPlanner
"""Any scheduler intent."""
