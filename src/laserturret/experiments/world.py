"""The simulated world of an experiment: the device simulators in one scene, with one
simulated participant standing at a given pose.

Unlike a demo's world (``runtime.world.build_world``), nothing is drawn at random here
but the participant: the turret stands at the Kobuki simulator's start pose and the
participant where the experiment puts them.
"""

from __future__ import annotations

from laserturret.config import Settings
from laserturret.geometry.frames import Pose4
from laserturret.geometry.pointing import BodyMeasures, PointingModel
from laserturret.runtime.compose import build_daemon_turret, build_mount, build_pointing
from laserturret.runtime.robot import Devices
from laserturret.runtime.simulated import (
    SimulatedImu,
    SimulatedKobukiBase,
    SimulatedLaser,
    SimulatedServoBus,
)
from laserturret.runtime.world import SimWorld
from laserturret.sim.experiment_scripts import Participant
from laserturret.sim.person import Person
from laserturret.sim.scene import Scene, ServoMounting
from laserturret.sim.scripts import Plan

#: An experiment's participant means no goal and draws no path: the recorder reads only
#: the scene of a :class:`SimWorld`, and the experiment's script replaces the plan.
NO_PLAN = Plan(goal_world=(0.0, 0.0), path_world=(), points_world=())


def base_in_world(settings: Settings) -> Pose4:
    """The turret's ``base_frame`` in the simulated world at the start."""
    sx, sy, syaw = settings.mobile_base.sim.start_pose
    return Pose4(sx, sy, 0.0, syaw) @ build_mount(settings.turret)


def build_scene(settings: Settings, devices: Devices, participant: Participant,
                person_pose: Pose4, seed: int) -> Scene:
    """The scene with ``participant`` standing at ``person_pose`` (``world``); their
    body is their own, the robot decodes their arm with the configured one."""
    assert isinstance(devices.servos, SimulatedServoBus)
    assert isinstance(devices.base, SimulatedKobukiBase)
    assert isinstance(devices.imu, SimulatedImu)
    assert isinstance(devices.laser, SimulatedLaser)
    configured = build_pointing(settings.body, settings.pointing)
    model = PointingModel(
        body=BodyMeasures.from_height(participant.height_m, settings.body.handedness),
        mount_quat=configured.mount_quat, arm_axis=configured.arm_axis,
        yaw_origin_rad=configured.yaw_origin_rad, max_range_m=configured.max_range_m)
    person = Person(model, participant.traits, seed=seed * 1000 + participant.index)
    return Scene(
        kobuki=devices.base.sim, servos=devices.servos.sim, board=devices.imu.board,
        diode=devices.laser.diode, turret=build_daemon_turret(settings.turret, settings.servos),
        mounting=ServoMounting(settings.servos.pan, settings.servos.tilt),
        mount=build_mount(settings.turret), person=person, person_pose=person_pose,
    )


def experiment_world(scene: Scene, experiment: str) -> SimWorld:
    """A :class:`SimWorld` around ``scene`` (its task is the experiment's script)."""
    return SimWorld(scene, NO_PLAN, experiment)
