"""MetaMotionR (MetaWear) over BLE: pure codec, GATT transport seam, async client."""
