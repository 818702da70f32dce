"""Talking to a real K-Team Koala: protocol, serial driver, emulator, real-time drive loop.

- `protocol`: the ASCII protocol as pure functions (framing, parsing, units, bit times), in the
  two dialects of the pre-2.5 Koala (`KOALA`) and the Koala 2.5 (`KOALA25`);
- `driver`: `KoalaDriver`, typed calls over any pyserial URL (device, pty, socket://), in the
  dialect the robot answers ``B`` in;
- `emulated_plant`: `EmulatedPlant`, the simulated koala-lab robot behind the emulator;
- `world`: `World`, walls and obstacles, and what the 16 infra-red sensors (pre-2.5) and the 9
  ultrasonic ones (2.5) read;
- `firmware`: `KoalaFirmware`, the pre-2.5 command set the emulator answers;
- `firmware25`: `Koala25Firmware`, the Koala 2.5's command set;
- `robots`: the plant each generation's emulated robot runs on (and the drive rehearses on);
- `recording`: `RecordStream`, the drive's record on disk as it goes;
- `emulator`: `KoalaEmulator`, a pseudo-terminal that speaks the protocol in real time, with
  the link's bit time and injectable faults (`ismc koala-emulator`);
- `drive`: the controller every Ts on a monotonic clock, with safe stops (`ismc drive`).
"""
from ismc.hardware.protocol import KoalaProtocolError

__all__ = ["KoalaProtocolError"]
