"""DDS (Fast DDS) environment for a loopback-only ROS 2 graph: tests, CI, the ROS demo.

:data:`LOOPBACK_PROFILE` is tb3nav's Fast DDS XML profile (UDPv4 on 127.0.0.1 only, no shared
memory, 127.0.0.1 as the initial discovery peer). Fast DDS reads it from
``FASTRTPS_DEFAULT_PROFILES_FILE`` when a process creates its first participant.
"""

from __future__ import annotations

import os
from pathlib import Path

LOOPBACK_PROFILE = Path(__file__).resolve().parent / "config" / "fastdds-localhost.xml"


def loopback_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: os.environ) set up for ROS 2 on loopback only, in ``domain_id``."""
    env = dict(os.environ if base is None else base)
    profile = str(LOOPBACK_PROFILE)
    env.update({"ROS_DOMAIN_ID": str(int(domain_id)), "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
                "FASTRTPS_DEFAULT_PROFILES_FILE": profile, "FASTDDS_DEFAULT_PROFILES_FILE": profile})
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)  # the profile decides
    env.pop("ROS_STATIC_PEERS", None)
    return env
