"""Suite-wide setup: ROS 2 (rclpy, Fast DDS) stays on loopback, one random domain per test.

Fast DDS reads its XML profile once per process, when the first participant is created, so
the profile is set here at import (before any test creates one); child processes inherit it.
The ``ros_domain`` fixture gives each test its own ROS_DOMAIN_ID (in this process's
environment and so in every child's), so tests never see each other's graphs. ``bench_args``
parses a benchmark module's own arguments (``add_arguments``), as ``tb3nav bench NAME`` does.
"""

from __future__ import annotations

import argparse
import os
import random

import pytest

from tb3nav.runtime.dds import LOOPBACK_PROFILE, loopback_env

os.environ.update(loopback_env(0))
os.environ.pop("ROS_DOMAIN_ID")

_domains = random.SystemRandom()


@pytest.fixture
def ros_domain(monkeypatch) -> int:
    """A random ROS_DOMAIN_ID (1..100) for this test, with the loopback-only Fast DDS profile."""
    assert LOOPBACK_PROFILE.is_file()
    domain = _domains.randint(1, 100)
    for k, v in loopback_env(domain).items():
        monkeypatch.setenv(k, v)
    return domain


@pytest.fixture
def bench_args():
    """``bench_args(module, *argv)``: the Namespace ``module.add_arguments`` parses from ``argv``."""
    def parse(module, *argv: str) -> argparse.Namespace:
        p = argparse.ArgumentParser()
        module.add_arguments(p)
        return p.parse_args(list(argv))

    return parse
