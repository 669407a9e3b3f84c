"""The simulated person hears the base's cues in order, one poll or many."""

from __future__ import annotations

from laserturret.devices.feedback import CUE_SOUND, Cue
from laserturret.sim.scene import next_cue


def sound(cue: Cue) -> int:
    s = CUE_SOUND[cue]
    assert s is not None
    return int(s)


def test_two_cues_in_one_poll_are_both_heard_in_turn() -> None:
    sounds: list[int | tuple[int, int]] = [sound(Cue.CONFIRMED), sound(Cue.RELLOC_DONE)]
    cue, at = next_cue(sounds, 0, (Cue.CONFIRMED,))
    assert (cue, at) == (Cue.CONFIRMED, 1)
    # The second one is still there for the next wait.
    assert next_cue(sounds, at, (Cue.RELLOC_DONE, Cue.RELLOC_REJECTED)) == (Cue.RELLOC_DONE, 2)


def test_unwanted_sounds_and_notes_are_passed_over() -> None:
    sounds: list[int | tuple[int, int]] = [(440, 100), sound(Cue.BUTTON), 99]
    assert next_cue(sounds, 0, (Cue.DONE,)) == (None, 3)
    sounds.append(sound(Cue.DONE))
    assert next_cue(sounds, 3, (Cue.DONE,)) == (Cue.DONE, 4)
