"""Messages of the simulator's hardware links: what a real device's cable or radio would carry.

The simulator publishes these; the sim drivers inside the real services consume them and feed the same
decoding code the hardware path uses (PMD frames, LD6002 bytes), so production code runs on the simulator.
"""

from __future__ import annotations

from typing import ClassVar

from common.messages.base import Delivery, Message


class BleNotification(Message, frozen=True, kw_only=True):
    """One BLE GATT notification or indication from a simulated peripheral (e.g. a PMD data frame)."""

    device_id: str
    characteristic: str  # UUID
    data: bytes


class BleWrite(Message, frozen=True, kw_only=True):
    """A GATT write from a central to a simulated peripheral (e.g. a PMD control-point request)."""

    DELIVERY: ClassVar[Delivery] = Delivery.COMMAND

    device_id: str
    characteristic: str
    data: bytes


class SerialBytes(Message, frozen=True, kw_only=True):
    """Bytes read from a simulated UART (the LD6002 radar's TinyFrame stream)."""

    device_id: str
    data: bytes


class SelfAnnotation(Message, frozen=True, kw_only=True):
    """A participant's retrospective self-annotation of one flagged moment (annotations.csv row)."""

    DELIVERY: ClassVar[Delivery] = Delivery.EVENT

    participant: str
    group: str
    task: int
    trial: int
    t_s: float  # seconds from trial start
    state: str  # one of the seven state names, lower case
    flag: str = ""  # why the moment was flagged: state_shift, error, assist_start, assist_end, check_in
