"""The small BLE GATT surface the PMD client needs, and its `bleak` implementation."""

from __future__ import annotations

import abc
import logging
from collections.abc import Callable

from bleak import BleakClient, BleakScanner
from bleak.backends import BleakBackend
from bleak.backends.device import BLEDevice

log = logging.getLogger(__name__)

NotifyCallback = Callable[[bytes], None]


class DeviceNotFoundError(ConnectionError):
    """No advertising device matched the configured address or name."""


class BleTransport(abc.ABC):
    """One peripheral's GATT client. Characteristics are named by UUID string; writes are with response."""

    @abc.abstractmethod
    async def connect(self) -> None:
        """Finds the device and connects; raises on failure (DeviceNotFoundError when it is not advertising)."""

    @abc.abstractmethod
    async def disconnect(self) -> None: ...

    @abc.abstractmethod
    async def mtu(self) -> int:
        """The negotiated ATT MTU of the current connection, in bytes."""

    @abc.abstractmethod
    def has_characteristic(self, uuid: str) -> bool: ...

    @abc.abstractmethod
    async def read(self, uuid: str) -> bytes: ...

    @abc.abstractmethod
    async def write(self, uuid: str, data: bytes) -> None: ...

    @abc.abstractmethod
    async def start_notify(self, uuid: str, callback: NotifyCallback) -> None:
        """Enables notifications or indications; `callback` runs on the event loop for each value."""

    @abc.abstractmethod
    async def stop_notify(self, uuid: str) -> None: ...

    @abc.abstractmethod
    def set_disconnect_callback(self, callback: Callable[[], None]) -> None:
        """`callback` runs (on the event loop) when the link drops without `disconnect()` being asked."""


class BleakTransport(BleTransport):
    """BleTransport over `bleak`: scans for the device by address or advertised name, then connects."""

    def __init__(self, *, address: str | None = None, name: str | None = None, scan_timeout_s: float = 10.0):
        if not (address or name):
            raise ValueError("BleakTransport needs a BLE address or an advertised name")
        self._address = address
        self._name = name
        self._scan_timeout_s = scan_timeout_s
        self._client: BleakClient | None = None
        self._on_disconnect: Callable[[], None] = lambda: None

    async def connect(self) -> None:
        device = await self._find()
        # A new BleakClient per connection, as bleak recommends after a disconnect.
        self._client = BleakClient(device, disconnected_callback=lambda _client: self._on_disconnect())
        await self._client.connect()

    async def _find(self) -> BLEDevice:
        if self._address:
            device = await BleakScanner.find_device_by_address(self._address, timeout=self._scan_timeout_s)
        else:
            device = await BleakScanner.find_device_by_name(self._name or "", timeout=self._scan_timeout_s)
        if device is None:
            raise DeviceNotFoundError(
                f"BLE device {self._address or repr(self._name)} not found in a {self._scan_timeout_s:g} s scan: "
                "is it charged, worn and not connected to another host?"
            )
        return device

    async def disconnect(self) -> None:
        if self._client is not None:
            await self._client.disconnect()

    async def mtu(self) -> int:
        client = self._require_client()
        backend = getattr(client, "_backend", None)
        # BlueZ reports 23 until the MTU is acquired through AcquireNotify/AcquireWrite (bleak's mtu_size example).
        if client.backend_id == BleakBackend.BLUEZ_DBUS and hasattr(backend, "_acquire_mtu"):
            try:
                await backend._acquire_mtu()
            except Exception as exc:  # the hack is backend-private; fall back to the reported value
                log.warning("could not acquire the BlueZ MTU for %s: %s", client.address, exc)
        return client.mtu_size

    def has_characteristic(self, uuid: str) -> bool:
        return self._require_client().services.get_characteristic(uuid) is not None

    async def read(self, uuid: str) -> bytes:
        return bytes(await self._require_client().read_gatt_char(uuid))

    async def write(self, uuid: str, data: bytes) -> None:
        await self._require_client().write_gatt_char(uuid, data, response=True)

    async def start_notify(self, uuid: str, callback: NotifyCallback) -> None:
        await self._require_client().start_notify(uuid, lambda _char, data: callback(bytes(data)))

    async def stop_notify(self, uuid: str) -> None:
        await self._require_client().stop_notify(uuid)

    def set_disconnect_callback(self, callback: Callable[[], None]) -> None:
        self._on_disconnect = callback

    def _require_client(self) -> BleakClient:
        if self._client is None:
            raise ConnectionError("BLE transport is not connected: call connect() first")
        return self._client
