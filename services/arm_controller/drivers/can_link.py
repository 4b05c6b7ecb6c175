"""A python-can bus with one reader thread; python-can is imported only when a link is opened."""

import threading
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

from .errors import ArmConnectionError, BackendUnavailableError
from .piper_codec import CanFrame

FrameHandler = Callable[[int, bytes], None]

_POLL_S = 0.02  # reader wake-up period: bounds how long close() waits for the thread
_SEND_TIMEOUT_S = 0.01


def import_python_can() -> ModuleType:
    """python-can, or an error naming the extra that provides it."""
    try:
        import can
    except ImportError as exc:
        raise BackendUnavailableError(
            "the piper arm backend needs python-can: pip install 'affective-shared-autonomy[piper]'"
        ) from exc
    return can


class CanLink:
    """Sends frames and hands every received data frame to `on_frame` from a reader thread."""

    def __init__(
        self,
        interface: str,
        channel: str,
        on_frame: FrameHandler,
        *,
        bitrate: int = 1_000_000,
        accept: Sequence[tuple[int, int]] = (),
    ) -> None:
        """`accept` lists (id, mask) pairs passed to the bus as receive filters; empty accepts everything."""
        self.interface, self.channel = interface, channel
        self._on_frame = on_frame
        self._bitrate = bitrate
        self._filters = [{"can_id": i, "can_mask": m, "extended": False} for i, m in accept] or None
        self._bus: Any = None
        self._can: ModuleType | None = None
        self._stop = threading.Event()
        self._reader: threading.Thread | None = None
        self.error: str | None = None

    @property
    def is_open(self) -> bool:
        return self._bus is not None

    @property
    def reader_alive(self) -> bool:
        return self._reader is not None and self._reader.is_alive()

    def open(self) -> None:
        """Open the bus and start the reader thread."""
        can = self._can = import_python_can()
        try:
            self._bus = can.Bus(
                interface=self.interface, channel=self.channel, bitrate=self._bitrate, can_filters=self._filters
            )
        except (can.CanError, OSError, ValueError) as exc:
            raise ArmConnectionError(
                f"cannot open CAN {self.interface}:{self.channel} ({exc}); for socketcan run "
                f"`sudo ip link set {self.channel} up type can bitrate {self._bitrate}`"
            ) from exc
        self.error = None
        self._stop.clear()
        self._reader = threading.Thread(
            target=self._read_loop, args=(can, self._bus), name=f"can-reader-{self.channel}", daemon=True
        )
        self._reader.start()

    def send(self, frame: CanFrame) -> None:
        """Send one standard-ID data frame; raise `ArmConnectionError` if the bus refuses it."""
        if self._bus is None or self._can is None:
            raise ArmConnectionError(f"CAN {self.interface}:{self.channel} is closed")
        msg = self._can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False)
        try:
            self._bus.send(msg, timeout=_SEND_TIMEOUT_S)
        except self._can.CanError as exc:
            raise ArmConnectionError(
                f"sending 0x{frame.arbitration_id:03X} on CAN {self.interface}:{self.channel} failed: {exc}"
            ) from exc

    def close(self) -> None:
        """Stop and join the reader thread, then shut the bus down."""
        self._stop.set()
        if self._reader is not None:
            self._reader.join()
            self._reader = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def _read_loop(self, can: ModuleType, bus: Any) -> None:
        while not self._stop.is_set():
            try:
                msg = bus.recv(timeout=_POLL_S)
            except can.CanError as exc:
                self.error = f"CAN {self.interface}:{self.channel} receive failed: {exc}"
                return
            if msg is not None and not (msg.is_error_frame or msg.is_remote_frame):
                self._on_frame(msg.arbitration_id, msg.data)
