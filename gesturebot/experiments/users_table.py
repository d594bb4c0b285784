"""``gesturebot users-table``: the paper's Table II, measured on simulated users.

For each user of a population: a world with the robot and that user 3.9 m ahead
(:data:`~gesturebot.sim.users.STANDING_DISTANCE_M`); once the
tracker has calibrated, the user performs each of the paper's four gestures once (the
training takes, taught to the recogniser), then each gesture ``probes`` more times. Every
probe is compared with every training template: J = DTW / threshold (R = 10), as in the
paper. The table is the mean J by executed gesture (rows) and template (columns): the
diagonal is intra-class, the rest inter-class. The paper's Table II, for reference: intra
0.47–0.61, inter 1.04–1.75.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

from ..paper import PAPER_TABLE_II
from ..recognition import dtw_distance
from ..recognition.thresholds import threshold
from ..sim.gestures import PAPER_GESTURES
from ..sim.users import STANDING_DISTANCE_M
from .outcomes import mean_cost_table

__all__ = ["PAPER_TABLE_II", "CostTable", "cost_table", "gesture_takes", "main_users_table",
           "user_stages"]  # fmt: skip


@dataclass
class CostTable:
    """Mean J, rows executed, columns known (the paper's four gestures)."""

    mean: np.ndarray
    samples: dict[tuple[str, str], list[float]] = field(default_factory=dict)
    lost_takes: int = 0

    @property
    def intra(self) -> np.ndarray:
        return np.diag(self.mean)

    @property
    def inter(self) -> np.ndarray:
        return self.mean[~np.eye(len(self.mean), dtype=bool)]


def user_stages(preset: str, users: int, seed: int, render: bool, stream: int, only=None,
                distance: float = STANDING_DISTANCE_M):  # fmt: skip
    """Per user of ``preset``: (index, user, rng, (world, human, tracker)) — the user
    ``distance`` m before the robot, at rest, the tracker calibrated. The caller closes the
    world. ``only``: the indexes to stage (default all); each user's stage is the same
    either way."""
    from ..sim.tracker import TrackerConfig
    from ..sim.users import Population
    from ..sim.world import World

    for u, user in enumerate(Population(preset, seed).draw(users)):
        if only is not None and u not in only:
            continue
        rng = np.random.default_rng(np.random.SeedSequence([seed, u, stream]))
        config = TrackerConfig() if render else TrackerConfig(occlusion=False)
        world = World(seed=seed * 1000 + u)
        robot = world.add_turtlebot()
        human = world.add_humanoid(user.height, x=distance, y=0.0)
        # occlusion is ray casts: no image is drawn (it would change nothing reported)
        tracker = world.add_tracker(robot, config, render=False)
        human.set_angles(user.pose("idle", rng))
        world.run(config.calibration_delay + 0.5)
        yield u, user, rng, (world, human, tracker)


def cost_table(preset: str = "novice", users: int = 10, seed: int = 0, probes: int = 4,
               render: bool = True, band: int = 10, progress=None) -> CostTable:  # fmt: skip
    """Measure the table for ``users`` users of ``preset`` (see the module docstring)."""
    from ..sim.takes import watch

    samples: dict[tuple[str, str], list[float]] = {
        (e, k): [] for e in PAPER_GESTURES for k in PAPER_GESTURES
    }
    measured: list[tuple[str, dict[str, float]]] = []
    lost = 0
    for u, user, rng, (world, human, tracker) in user_stages(preset, users, seed, render, 5):
        with world:
            templates = {}
            for name in PAPER_GESTURES:
                take = watch(world, human, tracker, user.perform(name, rng, training=True))
                if take.features is None:
                    lost += 1
                    continue
                templates[name] = take.features
            for name in PAPER_GESTURES:
                for _ in range(probes):
                    take = watch(world, human, tracker, user.perform(name, rng))
                    if take.features is None:
                        lost += 1
                        continue
                    costs = {known: float(dtw_distance(take.features, tmpl, band) / threshold(tmpl))
                             for known, tmpl in templates.items()}  # fmt: skip
                    measured.append((name, costs))
                    for known, j in costs.items():
                        samples[(name, known)].append(j)
        if progress:
            progress(f"user {u + 1}/{users} done")
    return CostTable(mean_cost_table(measured, PAPER_GESTURES), samples, lost)


def gesture_takes(gestures, preset: str = "novice", users: int = 3, executions: int = 3,
                  seed: int = 0, render: bool = False, progress=None) -> dict:  # fmt: skip
    """Features (N, 6) of simulated users performing ``gestures`` through the tracker.

    Each of ``users`` users of ``preset`` stands ``STANDING_DISTANCE_M`` before the robot
    and performs every gesture ``executions`` times (the first as a training take, the
    others as commands).
    Returns ``{(user, gesture): [features, ...]}``; takes the tracker lost are left out.
    Deterministic for a seed.
    """
    from ..sim.takes import watch

    out: dict[tuple[int, str], list[np.ndarray]] = {}
    for u, user, rng, (world, human, tracker) in user_stages(preset, users, seed, render, 9):
        with world:
            for name in gestures:
                for k in range(executions):
                    take = watch(world, human, tracker, user.perform(name, rng, training=k == 0))
                    if take.features is not None:
                        out.setdefault((u, name), []).append(take.features)
        if progress:
            progress(f"user {u + 1}/{users} done")
    return out


def main_users_table(args) -> int:
    out = sys.stdout
    mode = "a 160 x 120 camera, occlusion on" if args.render else "occlusion off"
    print(f"gesturebot users-table: {args.users} '{args.preset}' users, seed {args.seed}, "
          f"{args.probes} probes per gesture, tracker with {mode}",
          file=out, flush=True)  # fmt: skip
    from ..progress import bar

    with bar(args.users, "users", unit="user") as progress:
        table = cost_table(args.preset, args.users, args.seed, args.probes, args.render,
                           progress=lambda m: progress.update(1, note=m))  # fmt: skip
    print("mean J (rows executed, columns known; the paper's Table II in brackets)", file=out)
    print("  " + " " * 22 + "".join(f"{i + 1:>14}" for i in range(4)), file=out)
    for i, name in enumerate(PAPER_GESTURES):
        cells = "".join(f"{table.mean[i, j]:7.2f} [{PAPER_TABLE_II[i, j]:4.2f}]" for j in range(4))
        print(f"  {i + 1} {name:<20}{cells}", file=out)
    intra, inter = table.intra, table.inter
    print(f"intra-class: {intra.min():.2f}–{intra.max():.2f} (mean {intra.mean():.2f}); "
          f"paper 0.47–0.61", file=out)  # fmt: skip
    print(f"inter-class: {inter.min():.2f}–{inter.max():.2f} (mean {inter.mean():.2f}); "
          f"paper 1.04–1.75", file=out)  # fmt: skip
    if table.lost_takes:
        print(f"takes the tracker lost (left out): {table.lost_takes}", file=out)
    return 0
