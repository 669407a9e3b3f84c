"""The Kobuki (TurtleBot2) base: serial codec, odometry, asyncio driver, controllers."""
