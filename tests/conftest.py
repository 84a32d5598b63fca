"""The tests live in folders that mirror the packages (tests/lang/ for tiltlab.engine.lang, ...).

pytest puts this folder on sys.path because this file is here, so every test imports the shared
helpers beside it (runtime_helpers, pg_server, chromium, cdp, dataclass_twin, paper_naming) by their
plain names.
"""
