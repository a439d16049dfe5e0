"""The safety rules, one small class each (pure numpy, no I/O).

Nav2 collision_monitor style: each rule one object with its parameters and its status name;
:class:`tb3nav.runtime.safety.SafetyGuard` applies them all, the most restrictive wins, and the
status names the rule that acted. Input rules (:mod:`~.base`) judge the inputs on every scan and
watchdog tick (a STOP: zero command and a state); command rules filter the policy's command
(stop forward motion, replace it, or cap it). The table of rules, their status names and what
ends each stop: docs/runtime.md, "Safety layer". A new rule is a new class added to
:func:`tb3nav.runtime.safety.build_rules`; the controller does not change."""

from tb3nav.runtime.rules.base import STOP, LIMIT, CommandRule, InputRule, SafetyContext, Verdict

__all__ = ["STOP", "LIMIT", "CommandRule", "InputRule", "SafetyContext", "Verdict"]
