"""The simulated world: one place that holds the truth of a simulated run.

It ties the device simulators together the way the physical world does: the Kobuki
simulator's true pose carries the turret (``base_frame`` mounted on the robot); the
servo simulator's present positions and the laser diode's state put the dot on the
floor (or the configured wall); a :class:`~laserturret.sim.person.Person` standing at a
known pose in the world sees that dot, with their reaction delay, and wears the emulated
bracelet (the board's orientation source). Nothing here talks to the daemon except
through the devices' own protocols and the cues a person can hear.

Frames: ``world`` is the Kobuki simulator's world frame (x, y metres; the robot starts
at ``[mobile_base.sim] start_pose``); ``robot`` the base's body frame; ``base_frame``
the turret's (on the floor, under the pan axis); ``human`` the person's
``human_footprint``. Poses are :class:`~laserturret.geometry.frames.Pose4` (child in
parent).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections import deque
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from laserturret.config.servos import JointConfig
from laserturret.devices.feedback import CUE_SOUND, Cue
from laserturret.geometry.frames import Pose4
from laserturret.geometry.planes import FLOOR, Plane
from laserturret.geometry.turret import JointAngles, Turret
from laserturret.sim.kobuki import KobukiSim
from laserturret.sim.laser import SimLaserDiode
from laserturret.sim.metawear_board import MetaMotionR
from laserturret.sim.person import Person
from laserturret.sim.servo_bus import SimServoBus

FloatArray = NDArray[np.float64]

#: The world steps at the loop rate, like the person's eyes and the 50 Hz tick.
STEP_S = 0.02
#: Dot history kept for the person's lag and reaction (s).
HISTORY_S = 3.0
#: A button press lasts this long (s).
PRESS_S = 0.15


@dataclass(frozen=True, slots=True)
class ServoMounting:
    """How the simulated servos are really mounted: servo angle -> joint angle.

    Usually the configured calibration; a test of ``calibrate`` mounts them otherwise.
    """

    pan: JointConfig
    tilt: JointConfig


_CUE_OF_SOUND = {int(s): c for c, s in CUE_SOUND.items() if s is not None}


def next_cue(
    sounds: Sequence[int | tuple[int, int]], start: int, wanted: Collection[Cue]
) -> tuple[Cue | None, int]:
    """The first of ``wanted`` among the base's ``sounds[start:]`` (sound sequence
    numbers; notes are ``(note, ms)`` and mean no cue) and the index just after it;
    ``(None, len(sounds))`` when none of them is wanted (those were heard and passed)."""
    for i in range(start, len(sounds)):
        s = sounds[i]
        cue = _CUE_OF_SOUND.get(s) if isinstance(s, int) else None
        if cue is not None and cue in wanted:
            return cue, i + 1
    return None, len(sounds)


class Scene:
    """The world of a simulated run (see the module docstring).

    Args:
        kobuki, servos, board, diode: the device simulators.
        turret: the true turret geometry (``base_frame``).
        mounting: how the servos really sit (the truth behind the calibration).
        mount: ``base_frame`` in ``robot``.
        person: the person; ``person_pose``: their ``human`` frame in ``world``.
        surface: a wall the beam may meet before the floor, in ``base_frame`` (or the
            floor alone).
    """

    def __init__(
        self,
        *,
        kobuki: KobukiSim,
        servos: SimServoBus,
        board: MetaMotionR,
        diode: SimLaserDiode | None,
        turret: Turret,
        mounting: ServoMounting,
        mount: Pose4,
        person: Person,
        person_pose: Pose4,
        surface: Plane = FLOOR,
    ) -> None:
        self.kobuki = kobuki
        self.servos = servos
        self.board = board
        self.diode = diode
        self.turret = turret
        self.mounting = mounting
        self.mount = mount
        self.person = person
        self.person_pose = person_pose
        self.surface = surface
        self._history: deque[tuple[float, FloatArray | None]] = deque(
            maxlen=round(HISTORY_S / STEP_S))
        self._heard = 0
        self._task: asyncio.Task[None] | None = None
        board.source = person

    # --- truth ------------------------------------------------------------------------

    def robot_in_world(self) -> Pose4:
        """The robot's true pose."""
        p = self.kobuki.true_pose
        return Pose4(p.x_m, p.y_m, 0.0, p.yaw_rad)

    def base_in_world(self) -> Pose4:
        """The turret's ``base_frame`` in ``world`` now."""
        return self.robot_in_world() @ self.mount

    def base_in_human(self) -> Pose4:
        """The truth relloc estimates: ``base_frame`` in the person's ``human`` now."""
        return self.person_pose.inverse() @ self.base_in_world()

    def to_human(self, p_world: FloatArray) -> FloatArray:
        """A world point in the person's frame."""
        return self.person_pose.inverse().apply(p_world)

    def to_world(self, p_human: FloatArray) -> FloatArray:
        """A point of the person's frame in the world."""
        return self.person_pose.apply(p_human)

    def joints(self) -> JointAngles:
        """The turret's true joint angles (the servos' present positions)."""
        profile = self.servos.profile

        def joint(cfg: JointConfig) -> float:
            ticks = self.servos.servo(cfg.id).present_ticks
            servo_rad = (ticks - profile.center_tick) * profile.rad_per_tick
            return (servo_rad - math.radians(cfg.zero_offset_deg)) * cfg.direction

        return JointAngles(joint(self.mounting.pan), joint(self.mounting.tilt))

    def dot_world(self) -> FloatArray | None:
        """Where the dot really is (``None`` while the beam is off or hits nothing)."""
        if self.diode is not None and not self.diode.on:
            return None
        joints = self.joints()
        origin = self.turret.beam(joints).origin
        # The beam stops at the first surface it meets: the floor, or the wall before it.
        planes = (FLOOR,) if self.surface == FLOOR else (FLOOR, self.surface)
        hits = [h for h in (self.turret.hit(joints, plane) for plane in planes) if h is not None]
        if not hits:
            return None
        hit = min(hits, key=lambda h: float(np.linalg.norm(h - origin)))
        return self.base_in_world().apply(hit)

    def dot_at(self, age_s: float) -> FloatArray | None:
        """The dot as it was ``age_s`` ago (the newest older sample)."""
        if not self._history:
            return None
        now = self._history[-1][0]
        for t, dot in reversed(self._history):
            if t <= now - age_s:
                return dot
        return self._history[0][1]

    # --- the person's senses and hands -----------------------------------------------

    async def hear(self, *wanted: Cue) -> Cue:
        """Wait until one of ``wanted`` is heard; returns it. Sounds played after it
        are left for the next call (two cues may come in one poll)."""
        while True:
            cue, self._heard = next_cue(self.kobuki.sounds, self._heard, wanted)
            if cue is not None:
                return cue
            await asyncio.sleep(STEP_S)

    async def press_button(self) -> None:
        """Press and release the bracelet's button."""
        self.board.press_button()
        await asyncio.sleep(PRESS_S)
        self.board.release_button()

    # --- running ----------------------------------------------------------------------

    def step(self, now_s: float) -> None:
        """One world step at loop time ``now_s``: record the dot, move the person."""
        dot = self.dot_world()
        dt = STEP_S if not self._history else max(0.0, now_s - self._history[-1][0])
        self._history.append((now_s, dot))
        seen = self.dot_at(self.person.traits.reaction_s)
        lagged = self.dot_at(max(0.0, self.person.traits.lag_s))
        self.person.step(
            dt,
            None if seen is None else self.to_human(seen),
            None if lagged is None else self.to_human(lagged),
        )

    async def run(self) -> None:
        """Step the world at :data:`STEP_S` until cancelled."""
        loop = asyncio.get_running_loop()
        while True:
            self.step(loop.time())
            await asyncio.sleep(STEP_S)

    def start(self) -> None:
        """Start stepping in the background."""
        self._task = asyncio.get_running_loop().create_task(self.run(), name="sim-scene")

    async def close(self) -> None:
        """Stop stepping."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
