"""Replay: a recording re-drives the device roles, so a recorded run goes through the
current code again and its decisions can be compared with the recorded ones.

``timeline`` reads the recorded device streams, ``backends`` plays them as the
``replay`` backend of each role, ``decisions`` extracts and compares what two runs
decided, ``session`` runs a recorded demo again (``laserturret replay``).
"""
