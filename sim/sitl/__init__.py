"""The simulator as a MAVLink autopilot that behaves as ArduCopter does."""
