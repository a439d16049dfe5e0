"""The safety rules, one small class each (pure numpy, no I/O).

Modelled on Nav2's collision_monitor: each rule is one object with its parameters, its docs and
its status name; :class:`tb3nav.runtime.safety.SafetyGuard` applies all of them, the most
restrictive wins, and the status names the rule that acted.

Two kinds (:mod:`tb3nav.runtime.rules.base`):

- **input rules** judge the inputs, on every scan and every watchdog tick: a STOP verdict gives
  a zero command and names the controller state (``stale``, ``lidar_failed``, ...);
- **command rules** filter the policy's command on every scan: they stop forward motion, replace
  the command (shield, escape turn) or cap it (LIMIT).

========================  =================================  ===========================================
rule                      module                             status names
========================  =================================  ===========================================
stale input               :mod:`~.stale`                     ``no_scan``, ``stale_scan``, ``no_odom``, ``stale_odom``
frozen input              :mod:`~.frozen`                    ``scan_frozen``, ``odom_frozen_stamp``
lidar failed              :mod:`~.lidar`                     ``lidar_failed``, ``blind_scan``
odometry frozen           :mod:`~.odom`                      ``odom_frozen``
progress                  :mod:`~.progress`                  ``stuck``
collision arc             :mod:`~.collision`                 ``collision_stop``, ``collision_shield``, ``collision_escape``
open space                :mod:`~.lidar`                     ``open_space_slow``
speed limits              :mod:`~.limits`                    ``clamp_linear``, ``clamp_angular``, ``non_finite_command``
========================  =================================  ===========================================

A new rule is a new class here, added to :func:`tb3nav.runtime.safety.build_rules`; the
controller's scan callback does not change.
"""

from tb3nav.runtime.rules.base import STOP, LIMIT, CommandRule, InputRule, SafetyContext, Verdict

__all__ = ["STOP", "LIMIT", "CommandRule", "InputRule", "SafetyContext", "Verdict"]
