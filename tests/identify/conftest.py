"""Shared fixtures for this area's tests."""

import sys

import pytest


@pytest.fixture(autouse=True)
def _fresh_platform_parsers():
    """aaubot.platform.commands caches its shared `decode` subparsers at module level, so a
    second build_parser() in one process conflicts (reported to its owner); clear the cache
    before each test that may call aaubot.cli.main().  A no-op once that is fixed."""
    module = sys.modules.get("aaubot.platform.commands")
    if module is not None and isinstance(getattr(module, "_SHARED", None), dict):
        module._SHARED.clear()
    yield
