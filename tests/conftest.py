"""The tests live in folders that mirror the packages (tests/lang/ for tiltlab.engine.lang, ...).

pytest puts this folder on sys.path because this file is here, so every test imports the shared
helpers beside it (runtime_helpers, pg_server, chromium, cdp, dataclass_twin, paper_naming) by their
plain names.
"""

import pytest


def pytest_collection_modifyitems(config, items):
    """Tests marked `slow` (long statistical checks) run only when asked for: `-m slow`."""
    if "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow: run with -m slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
