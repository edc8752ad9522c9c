"""sim_bridge: a PX4-like MAVLink vehicle emulator (work in progress; see docs/emulator.md)."""
