"""The experiments of thesis chapter 4, on the robot or with simulated participants.

One module per experiment (:mod:`.pointing_feedback`, :mod:`.relloc`), each an explicit
state machine like the demos of ``runtime/demos``; :mod:`.session` runs one participant
on one robot and records it; :mod:`.operator` is the person running the experiment (a
terminal on the robot, the simulated world's own pace in simulation).
"""
