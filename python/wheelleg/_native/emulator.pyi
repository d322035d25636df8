"""Device emulators answering on pseudo-terminals, for tests and the digital twin."""

from types import TracebackType
from typing import Any, final

class _Emulator:
    """What every emulator has (stub only: no such base class at runtime)."""

    @property
    def port(self) -> str:
        """The pseudo-terminal path to open, like a real serial device."""
    def state(self) -> dict[str, Any]:
        """The device's state now, a dict (see the class docstring)."""
    def inject(
        self, fault: str, count: int = 1, delay_s: float = 0.0, data: bytes | None = None
    ) -> None:
        """Appends the `fault` to the plan: `"drop"` (the next `count` replies are not sent),
        `"corrupt"` (their checksum is wrong), `"late"` (sent `delay_s` late),
        `"partial"` (cut in half), `"garbage"` (the next reply replaced by `data`),
        `"disconnect"` (the device is unplugged).
        """
    def clear_faults(self) -> None:
        """Removes every pending fault."""
    def disconnect(self) -> None:
        """Unplugs the device now and waits until the port is closed."""
    def stats(self) -> dict[str, Any]:
        """The emulator thread's counters: `bytes_received`, `replies_produced`,
        `bytes_sent`, `faulted_replies`, `disconnected`.
        """
    @property
    def connected(self) -> bool:
        """Whether the device is still connected."""
    def close(self) -> None:
        """Stops the emulator thread and closes the pseudo-terminal. Idempotent."""
    def __exit__(
        self,
        _exc_type: type[BaseException] | None = None,
        _exc: BaseException | None = None,
        _tb: TracebackType | None = None,
    ) -> bool:
        """Closes the emulator."""

@final
class RoboClawEmulator(_Emulator):
    """An emulated RoboClaw. `state()`: `address`, `duty` (fractions of full, M1/left and
    M2/right), `speed` and `encoder` (counts/s, counts), `mode` (`"duty"` / `"speed"` each),
    `stopped`, `battery_volts`, `firmware`, `serial_timeout_s`, `timeouts_tripped`, `commands`
    (names, in order: the latest 1,024), `commands_dropped` (older commands no longer listed),
    `bad_crc_packets`, `unknown_packets`, `disconnected`, `time_s`.

    Made stopped, answering at packet serial `address` on a new pseudo-terminal (`port`).
    """

    def __new__(cls, address: int = 0x80) -> RoboClawEmulator: ...
    def set_battery_volts(self, volts: float) -> None:
        """Sets the emulated main battery voltage to `volts` (0-6553.5)."""
    def __enter__(self) -> RoboClawEmulator: ...

@final
class SabertoothEmulator(_Emulator):
    """An emulated Sabertooth. `state()`: `address`, `autobauded`, `duty` (fractions of full,
    motor 1/left and 2/right), `motor` (raw -127..127), `stopped`, `serial_timeout_s`,
    `timeouts_tripped`, `commands` (names, in order: the latest 1,024), `commands_dropped`
    (older commands no longer listed), `ignored_packets`, `disconnected`, `time_s`.

    Made stopped, answering at packetized serial `address` on a new pseudo-terminal (`port`).
    """

    def __new__(cls, address: int = 128) -> SabertoothEmulator: ...
    def __enter__(self) -> SabertoothEmulator: ...

@final
class Ssc32Emulator(_Emulator):
    """An emulated SSC-32. `state()`: `pulses` (32 pulses now, us, 0 = off), `moving`,
    `connected`, `ignored_lines`, `commands` (names of the commands received, in order: the
    latest 256), `commands_dropped` (older commands no longer listed), `time_s`.

    Made with every output off, answering on a new pseudo-terminal (`port`).
    """

    def __new__(cls) -> Ssc32Emulator: ...
    def __enter__(self) -> Ssc32Emulator: ...

@final
class MaestroEmulator(_Emulator):
    """An emulated Pololu Maestro. `state()`: `pulses` (per channel now, us, 0 = off), `moving`,
    `errors`, `connected`, `commands` (names, in order: the latest 256), `commands_dropped` (older
    commands no longer listed).

    Made with `channels` channels (6, 12, 18 or 24), Pololu device number `device`, `crc` on or
    off, every output off, answering on a new pseudo-terminal (`port`).
    """

    def __new__(
        cls, channels: int = 24, device: int = 12, crc: bool = False
    ) -> MaestroEmulator: ...
    def __enter__(self) -> MaestroEmulator: ...

__all__ = ["MaestroEmulator", "RoboClawEmulator", "SabertoothEmulator", "Ssc32Emulator"]
