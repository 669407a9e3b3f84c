"""``laserturret relloc demo``: a whole relloc on the simulated devices, in real time.

The real MetaWear client talks to the bracelet emulator, worn by a simulated person;
the real Dynamixel driver (dynamixel-sdk) drives the servo-bus simulator over a pty;
the turret draws the infinity shape at 50 Hz, the rays are paired with the dots and
relloc solves off the loop. Then the turret marks where it thinks the person stands.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys

from laserturret.cli import EXIT_NO_ANSWER, EXIT_OK, EXIT_USAGE
from laserturret.cli._args import participant_problems
from laserturret.config import Settings, load_settings
from laserturret.devices.metawear.client import MetaWearImu
from laserturret.geometry.frames import wrap_angle
from laserturret.geometry.turret import Unreachable
from laserturret.relloc.participant import ParticipantParams
from laserturret.runtime.compose import (
    build_infinity,
    build_pointing,
    build_servo_bus,
    build_solver_settings,
    build_turret,
)
from laserturret.runtime.loop import run
from laserturret.runtime.relloc_session import run_relloc_session
from laserturret.runtime.tick import monotonic_ns
from laserturret.sim.relloc_scenario import RellocScenario, user_position_error_m

#: How long the dot rests on the estimated user before the demo ends.
MARK_HOLD_S = 0.5


def register_demo(cmds: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``relloc demo`` to the relloc command group."""
    demo = cmds.add_parser("demo", help="run a whole relloc on the simulated devices (~7 s)")
    demo.add_argument("--seed", type=int, default=3, help="where the person stands (default 3)")
    demo.add_argument("--lag", type=float, default=0.25, metavar="S",
                      help="the person's reaction lag in seconds (default 0.25)")
    demo.add_argument("--noise-deg", type=float, default=2.0, metavar="D",
                      help="RMS pointing noise in degrees (default 2)")
    demo.add_argument("--json", action="store_true", help="print one JSON object")
    demo.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    problems = participant_problems(args.lag, args.noise_deg, args.seed)
    if problems:
        print(f"laserturret: relloc demo: {'; '.join(problems)}", file=sys.stderr)
        return EXIT_USAGE
    settings = load_settings(args.config)
    params = ParticipantParams(lag_s=args.lag, noise_deg=args.noise_deg)
    report = run(_run(settings, params, args.seed), settings.loop.event_loop)
    if args.json:
        print(json.dumps(report))
    else:
        for key, value in report.items():
            print(f"{key:22s} {value}")
    return EXIT_OK if report["accepted"] else EXIT_NO_ANSWER


async def _run(settings: Settings, params: ParticipantParams, seed: int) -> dict[str, object]:
    turret = build_turret(settings.turret)
    trajectory = build_infinity(settings.trajectory)
    model = build_pointing(settings.body, settings.pointing)
    scenario = RellocScenario.make(model, params, seed, settings.trajectory.center_m)
    # The demo always drives the simulator, whatever backend the config names.
    servos = build_servo_bus(settings.servos.model_copy(update={"backend": "sim"}))
    imu = MetaWearImu(settings.imu, scenario.board.transport_factory)
    await servos.start()
    try:
        await imu.start()
        try:
            scenario.start_following(trajectory)
            session = await run_relloc_session(
                servos=servos, imu=imu, turret=turret, pointing=model,
                trajectory=trajectory, settings=build_solver_settings(settings.relloc),
            )
            result = session.result
            marked: object = None
            if result.pose is not None:
                # Thesis 4.2: the turret points at where it believes the user stands.
                user = result.pose.inverse()
                mark = turret.solve((user.tx, user.ty, 0.0))
                if isinstance(mark, Unreachable):
                    marked = f"not marked: {mark.reason.name.lower()}"
                else:
                    servos.command(mark.pan_rad, mark.tilt_rad, monotonic_ns())
                    marked = [round(user.tx, 3), round(user.ty, 3)]
                    await asyncio.sleep(MARK_HOLD_S)
        finally:
            await imu.close()
    finally:
        await servos.close()
    true_user = scenario.user_in_base()
    status = servos.status()
    return {
        "accepted": result.accepted,
        "reason": result.reason.value,
        "true_user_base_m": [round(true_user[0], 3), round(true_user[1], 3)],
        "marked_user_base_m": marked,
        "user_error_m": None if result.pose is None
        else round(user_position_error_m(scenario.true_pose, result.pose), 3),
        "yaw_error_deg": None if result.pose is None
        else round(math.degrees(abs(wrap_angle(result.pose.yaw - scenario.true_pose.yaw))), 2),
        "residual_deg": round(result.residual_deg, 2) if math.isfinite(result.residual_deg)
        else None,
        "lag_s": round(result.lag_s, 3),
        "n_pairs": result.n_pairs,
        "solve_ms": round(result.solve_ms, 2),
        "dots_commanded": session.dots_commanded,
        "rays": session.rays,
        "servo_syncwrites": status.sent,
        "tick_overruns": session.ticks.overruns,
        "tick_lateness_p99_ms": round(session.ticks.lateness_p99_ms, 2),
    }
