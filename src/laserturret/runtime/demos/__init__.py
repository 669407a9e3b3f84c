"""The demos of the thesis (3.6, 4.3), one module each, each an explicit state machine."""
