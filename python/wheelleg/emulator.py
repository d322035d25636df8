"""Device emulators answering on pseudo-terminals, for tests, demos and the digital twin.

Each emulator runs rover-hal's model of the device (Rust) on the master side of a pty; open its
``.port`` with the matching device class exactly as you would open ``/dev/ttyUSB0``:

>>> import wheelleg
>>> from wheelleg.emulator import RoboClawEmulator
>>> with RoboClawEmulator() as emu, wheelleg.RoboClaw(emu.port) as motors:
...     motors.set_duty(0.5, -0.25)
...     [round(duty, 3) for duty in emu.state()["duty"]]
[0.5, -0.25]

(A duty travels as a 16-bit fraction of 32767, so the device holds 0.50002 for 0.5.)
``.state()`` is the device's state as a dict, ``.stats()`` the emulator's counters.
The SSC-32 and the Sabertooth acknowledge nothing: their ``state()`` shows a command once the
emulator has read it, which for the SSC-32 is certain after a query (``is_moving()``,
``positions()``, ``version()``) has been answered.

``.inject(fault, count=1, delay_s=0.0, data=None)`` plans a fault: ``"drop"``, ``"corrupt"``,
``"late"``, ``"partial"``, ``"garbage"`` or ``"disconnect"``.
"""

from wheelleg._native.emulator import (
    MaestroEmulator,
    RoboClawEmulator,
    SabertoothEmulator,
    Ssc32Emulator,
)

__all__ = ["MaestroEmulator", "RoboClawEmulator", "SabertoothEmulator", "Ssc32Emulator"]
