"""Devices: the Device contract and everything behind it.

- ``base``: Sample, Command, DeviceProfile, the Device / SimulatedDevice protocols.
- ``safety``: SafetyLimits, the gate every command passes (clamps, rate, watchdog).
- ``registry``: device names (``--device``) → a Device for one level.
- ``input_hub``: pygame keyboard/mouse/gamepad events → levels.base.InputState.
- ``udp``, ``lsl``: real backends (robot over UDP, Lab Streaming Layer inlet).
- ``replay``: a recorded session as a device.

Protocols and mapping conventions: docs/protocols.md.
"""
