"""Ctrl-C with a Dask client: distributed's cancel race leaves no traceback behind."""

from __future__ import annotations

import logging
import sys

from thrustalloc.interrupts import quiet_dask_cancel_race


def _error_from(filename: str, function: str) -> tuple:
    """exc_info of a NameError raised in ``function`` of a module at ``filename``."""
    source = f"def {function}():\n    if future is not None:\n        pass\n    future = 1\n"
    namespace: dict = {}
    exec(compile(source, filename, "exec"), namespace)
    try:
        namespace[function]()
    except NameError:
        return sys.exc_info()
    raise AssertionError("no NameError")


def _passes(exc_info: tuple) -> bool:
    record = logging.LogRecord(
        "tornado.application", logging.ERROR, __file__, 1, "Exception in callback", (), exc_info
    )
    log = logging.getLogger("tornado.application")
    return all(f.filter(record) for f in log.filters)


def test_the_cancel_race_of_distributed_sync_is_dropped():
    quiet_dask_cancel_race()
    assert not _passes(_error_from("/x/site-packages/distributed/utils.py", "cancel"))


def test_other_errors_of_tornado_callbacks_still_show():
    quiet_dask_cancel_race()
    assert _passes(_error_from("/x/site-packages/distributed/utils.py", "other"))
    assert _passes(_error_from("/x/site-packages/distributed/core.py", "cancel"))
    try:
        raise ValueError("not a NameError")
    except ValueError:
        assert _passes(sys.exc_info())
