"""One check at a time per document, on the newest text: a change waits a short debounce, then its
check runs on a worker thread; a newer change cancels both the waiting and the running check (the
checker asks `cancelled()` before every statement), so an editor never waits for text it has replaced."""

from __future__ import annotations

import asyncio
import threading
from concurrent.futures import ThreadPoolExecutor

from tiltlab.engine.core.check.checker import CheckCancelled

DEBOUNCE_S = 0.1  # a fast typist's keystrokes are ~0.1-0.2 s apart: one check per pause, not per key


class CheckScheduler:
    """`run(key, payload, cancelled)` on a worker thread, `publish(key, result)` back on the event loop."""

    def __init__(self, run, publish, debounce_s: float = DEBOUNCE_S):
        self.run, self.publish, self.debounce_s = run, publish, debounce_s
        self.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tiltlab-check")
        self.pending: dict[str, tuple[asyncio.Task, threading.Event]] = {}

    def submit(self, key: str, payload, *, now: bool = False) -> None:
        """Check `payload` for `key` after the debounce (at once with `now`), superseding the last one."""
        self.cancel(key)
        stop = threading.Event()
        task = asyncio.get_running_loop().create_task(self._check(key, payload, stop, 0.0 if now else self.debounce_s))
        self.pending[key] = (task, stop)

    def cancel(self, key: str) -> None:
        old = self.pending.pop(key, None)
        if old is not None:
            old[1].set()  # a running check stops at its next statement
            old[0].cancel()

    async def _check(self, key: str, payload, stop: threading.Event, delay_s: float) -> None:
        if delay_s:
            await asyncio.sleep(delay_s)
        loop = asyncio.get_running_loop()
        try:
            result = await loop.run_in_executor(self.worker, self.run, key, payload, stop.is_set)
        except CheckCancelled:
            return
        if stop.is_set():
            return
        if self.pending.get(key, (None, None))[1] is stop:
            del self.pending[key]
        self.publish(key, result)

    def close(self) -> None:
        for key in list(self.pending):
            self.cancel(key)
        self.worker.shutdown(wait=False, cancel_futures=True)
