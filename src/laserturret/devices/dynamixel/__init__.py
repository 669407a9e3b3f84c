"""Dynamixel servos: packet codec, model profiles, the driver on dynamixel-sdk."""
