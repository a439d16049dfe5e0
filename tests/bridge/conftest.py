"""Fixtures for bridge tests: real zenoh sessions on 127.0.0.1, multicast scouting off."""

from __future__ import annotations

import socket
import time
from typing import Callable, Iterator

import pytest

pytest.importorskip("zenoh")
pytest.importorskip("rosbags")

from tb3nav.bridge.session import SessionConfig, open_session  # noqa: E402


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(pred: Callable[[], bool], timeout: float = 5.0, period: float = 0.01) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(period)
    return pred()


@pytest.fixture(name="wait_until")
def wait_until_fixture() -> Callable[..., bool]:
    return wait_until


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def session_pair(endpoint: str) -> Iterator[tuple[object, object]]:
    """(listening peer, client connected to it)."""
    a = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    b = open_session(SessionConfig(mode="client", connect=[endpoint]))
    try:
        yield a, b
    finally:
        b.close()
        a.close()
