"""Pure geometry (numpy, no I/O): frames, planes, turret kinematics, pointing, trajectories."""
