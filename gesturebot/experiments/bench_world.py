"""``gesturebot bench-world``: simulated seconds per wall-clock second.

The scene of every case: a TurtleBot 2 backing away slowly (0.05 m/s, so the wheels and
contacts are simulated) from one 1.75 m humanoid 2.8 m ahead, who waves the right arm
(pose updates at 30 Hz); the skeleton tracker at 30 Hz, physics at 240 Hz, one process
pinned to one core. Cases:

- ``occlusion 160x120`` — the study's tracker: a 160 × 120 depth camera, occlusion by one
  ray per joint through its pixel (no image drawn);
- ``images 160x120`` — the same, and the depth and segmentation images drawn at every
  capture as well (what every capture cost before occlusion moved to rays: the baseline
  the first case is measured against, in the same run);
- ``images 320x240`` — the same at 320 × 240;
- ``no occlusion`` — the tracker from geometry and the noise model alone.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

__all__ = ["WorldBenchResult", "main_world_bench", "run_world_bench"]

#: Goals (issues 4 and 26), in simulated seconds per wall second.
GOALS = {"occlusion 160x120": 25.0, "images 160x120": 5.0, "images 320x240": None,
         "no occlusion": 50.0}  # fmt: skip


@dataclass
class WorldBenchResult:
    case: str
    simulated: float  # s
    wall: float  # s
    frames: int  # skeleton frames reported

    @property
    def speed(self) -> float:
        """Simulated seconds per wall second."""
        return self.simulated / self.wall


def _wave(t: float) -> dict[str, float]:
    return {"right_shoulder_abduction": 1.2 + 0.4 * math.sin(2.0 * t),
            "right_elbow_flexion": 1.0 + 0.5 * math.sin(3.0 * t)}  # fmt: skip


def run_case(case: str, seconds: float, seed: int = 0) -> WorldBenchResult:
    from ..sim.camera import CameraSpec
    from ..sim.tracker import TrackerConfig
    from ..sim.world import World

    with World(seed=seed) as world:
        robot = world.add_turtlebot()
        person = world.add_humanoid(1.75, x=2.8, y=0.0)
        person.script = _wave
        config = TrackerConfig(occlusion=case != "no occlusion", calibration_delay=0.5)
        w, h = (320, 240) if "320" in case else (160, 120)
        tracker = world.add_tracker(robot, config, CameraSpec(width=w, height=h),
                                    render=case.startswith("images"))  # fmt: skip
        robot.command(-0.05, 0.0)  # backs away slowly: the user stays in view
        world.run(0.2)  # warm-up: first render, caches
        tracker.poll()
        start = time.perf_counter()
        world.run(seconds)
        wall = time.perf_counter() - start
        return WorldBenchResult(case, seconds, wall, len(tracker.poll()))


def run_world_bench(seconds: float = 10.0, repeats: int = 3, seed: int = 0,
                    progress=None) -> list[WorldBenchResult]:  # fmt: skip
    """Each case ``repeats`` times; keeps the fastest run of each (the machine's noise
    only ever slows a run down)."""
    results = []
    for case in GOALS:
        runs = []
        for _ in range(repeats):
            runs.append(run_case(case, seconds, seed))
            if progress:
                progress(f"{case}: {runs[-1].speed:.1f}x real time")
        results.append(min(runs, key=lambda r: r.wall))
    return results


def main_world_bench(args) -> int:
    print(
        f"gesturebot bench-world: {args.seconds:g} simulated s per run, best of "
        f"{args.repeats}; physics 240 Hz, poses and tracker 30 Hz, one core",
        flush=True,
    )

    def progress(msg: str) -> None:
        print(f"  … {msg}", flush=True)

    cores = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    try:
        if cores:  # one core, as the goal says (Linux); restored afterwards
            os.sched_setaffinity(0, {min(cores)})
        results = run_world_bench(args.seconds, args.repeats, args.seed, progress)
    finally:
        if cores:
            os.sched_setaffinity(0, cores)
    print(f"  {'case':<18} {'sim s / wall s':>15} {'goal':>8} {'frames':>7}")
    for r in results:
        goal = GOALS[r.case]
        mark = "" if goal is None else ("  meets" if r.speed >= goal else "  BELOW GOAL")
        goal_s = "" if goal is None else f"≥ {goal:g}x"
        print(f"  {r.case:<18} {r.speed:>14.1f}x {goal_s:>8} {r.frames:>7}{mark}")
    by = {r.case: r for r in results}
    print(f"  occlusion by rays / images at every capture (160 x 120): "
          f"{by['occlusion 160x120'].speed / by['images 160x120'].speed:.1f}x")  # fmt: skip
    return 0  # a benchmark reports; it does not judge (the machine may be slow or busy)
