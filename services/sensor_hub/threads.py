"""Each device runs its blocking loop on its own thread, so one stuck or failing device never stalls another."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

log = logging.getLogger(__name__)


class DeviceThread:
    """Runs `run()` (a device's loop, which returns once `stop()` asked it to) on a named daemon thread."""

    def __init__(self, name: str, run: Callable[[], None], stop: Callable[[], None]):
        self.name = name
        self._run = run
        self._stop = stop
        self._thread = threading.Thread(target=self._main, name=name, daemon=True)
        self.error: BaseException | None = None

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> bool:
        """Asks the loop to stop and waits up to `timeout_s`; False if the thread is still running."""
        self._stop()
        if self._thread.ident is None:  # never started
            return True
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.error("device thread %s did not stop within %.1f s", self.name, timeout_s)
        return not self._thread.is_alive()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _main(self) -> None:
        try:
            self._run()
        except Exception as exc:  # the loops catch their own errors; this records anything that escapes
            self.error = exc
            log.exception("device thread %s ended with an error", self.name)
