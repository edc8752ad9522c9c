"""What PX4 is on the wire, shared by the service and the emulator: its mode numbers and its parameters."""
