"""tb3nav.core is the one home of the contract, scan reduction, state builder, map grid and
policy protocols; their old runtime import paths are the same module objects."""

from __future__ import annotations

import importlib

import pytest


@pytest.mark.parametrize("name", ["contract", "scan", "state", "mapfile"])
def test_the_old_runtime_paths_are_the_core_modules(name):
    core = importlib.import_module(f"tb3nav.core.{name}")
    assert importlib.import_module(f"tb3nav.runtime.{name}") is core


def test_old_from_imports_keep_working():
    from tb3nav.core.contract import PolicyContract
    from tb3nav.core.policy_protocol import BatchPolicy, Policy
    from tb3nav.runtime import policy as rpolicy
    from tb3nav.runtime.contract import PolicyContract as Old

    assert Old is PolicyContract
    assert rpolicy.Policy is Policy and rpolicy.BatchPolicy is BatchPolicy
