"""Device emulators answering on pseudo-terminals, for tests and the digital twin."""

from types import TracebackType
from typing import Any, final

class _Emulator:
    """What every emulator has (stub only: no such base class at runtime)."""

    @property
    def port(self) -> str: ...
    def state(self) -> dict[str, Any]: ...
    def inject(
        self, fault: str, count: int = 1, delay_s: float = 0.0, data: bytes | None = None
    ) -> None: ...
    def clear_faults(self) -> None: ...
    def disconnect(self) -> None: ...
    def stats(self) -> dict[str, Any]: ...
    @property
    def connected(self) -> bool: ...
    def close(self) -> None: ...
    def __exit__(
        self,
        _exc_type: type[BaseException] | None = None,
        _exc: BaseException | None = None,
        _tb: TracebackType | None = None,
    ) -> bool: ...

@final
class RoboClawEmulator(_Emulator):
    """An emulated RoboClaw (packet serial)."""

    def __new__(cls, address: int = 0x80) -> RoboClawEmulator:
        """A stopped RoboClaw at ``address`` answering on a new pseudo-terminal."""
    def set_battery_volts(self, volts: float) -> None: ...
    def __enter__(self) -> RoboClawEmulator: ...

@final
class SabertoothEmulator(_Emulator):
    """An emulated Sabertooth (packetized serial)."""

    def __new__(cls, address: int = 128) -> SabertoothEmulator:
        """A stopped Sabertooth at ``address`` answering on a new pseudo-terminal."""
    def __enter__(self) -> SabertoothEmulator: ...

@final
class Ssc32Emulator(_Emulator):
    """An emulated SSC-32."""

    def __new__(cls) -> Ssc32Emulator:
        """An SSC-32 with every output off, answering on a new pseudo-terminal."""
    def __enter__(self) -> Ssc32Emulator: ...

@final
class MaestroEmulator(_Emulator):
    """An emulated Pololu Maestro."""

    def __new__(cls, channels: int = 24, device: int = 12, crc: bool = False) -> MaestroEmulator:
        """A Maestro with ``channels`` channels (6, 12, 18 or 24), Pololu device number
        ``device``, ``crc`` on or off, answering on a new pseudo-terminal."""
    def __enter__(self) -> MaestroEmulator: ...

__all__ = ["MaestroEmulator", "RoboClawEmulator", "SabertoothEmulator", "Ssc32Emulator"]
