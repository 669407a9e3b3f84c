"""The runtime: the 50 Hz tick and what runs on it."""
