"""Episode outcome codes (the ``info["outcome"]`` of the envs): defined here, once.

``OUTCOME_NONE`` while an episode runs; at its end goal, collision or timeout, or ``stuck``
when the deployed stack's progress checker dropped the goal (a failure, evaluation only). Pure
constants (no numba, no numpy) so that evaluation and plotting code can use them cheaply.
"""

from __future__ import annotations

OUTCOME_NONE = 0
OUTCOME_GOAL = 1
OUTCOME_COLLISION = 2
OUTCOME_TIMEOUT = 3
OUTCOME_STUCK = 4
OUTCOME_NAMES = {OUTCOME_NONE: "none", OUTCOME_GOAL: "goal", OUTCOME_COLLISION: "collision",
                 OUTCOME_TIMEOUT: "timeout", OUTCOME_STUCK: "stuck"}
OUTCOME_CODES = {name: code for code, name in OUTCOME_NAMES.items()}
