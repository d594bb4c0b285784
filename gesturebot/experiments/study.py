"""Running a scenario: simulated users teach and command the simulated robot, end to end.

For each user, a World with the robot, the user (and any bystanders) and the tracker, and
the robot's own loop (:class:`~gesturebot.interaction.loop.InteractionLoop`, the simulated
TurtleBot as its base: :mod:`gesturebot.experiments.session`). The user's actions follow
the scenario's protocol: teach each gesture once (T-pose, rest, gesture, idle, then answer
the controller's question with the behaviour; a demonstration the robot did not take is
made again, up to ``protocol.teach_attempts`` times in all), then the commands (attention
pose, rest, gesture, idle) in a seeded order, then any everyday motions. Nothing is
bypassed: the humanoid performs, the tracker sees, the controller segments by the poses,
the recogniser decides, and a recognised command runs its behaviour on the simulated base —
under the loop's watchdog and path guard, with the turn back to the user after it — which
can lose the user (the next action then waits until the tracker has them again).

The outcome of each command is read from the loop's events
(:func:`~gesturebot.experiments.outcomes.outcome`): *true positive* (the intended behaviour
ran), *false positive* (another one), *false negative* (none: rejected, refused, timed out
or lost). Everyday motions that run a behaviour are false positives too, counted per hour
of such motion. The results are :mod:`gesturebot.experiments.results`.
"""

from __future__ import annotations

from pathlib import Path

from ..recognition.engine import available_workers
from ..sim.users import Population
from .pool import pool_map
from .results import CommandResult, StudyResult
from .scenario import Scenario
from .session import run_user

__all__ = ["CommandResult", "StudyResult", "run_study"]


def run_study(scenario: Scenario, out_dir: str | Path | None = None, progress=None,
              workers: int | None = None, rerun: str | Path | None = None,
              rerun_depth_hz: float = 1.0,
              profile_dir: str | None = None) -> StudyResult:  # fmt: skip
    """Run ``scenario``, one user per process on up to ``workers`` cores (default: all this
    process may use). Users are independent (each has its own world and seeds), so the
    result does not depend on how many run at once. If ``out_dir`` is given, the event
    log goes to ``out_dir/events.jsonl`` (in user order). ``rerun``: an ``.rrd`` path that
    receives the whole study for rerun's viewer (each user under ``user_NN``, depth images
    ``rerun_depth_hz`` times per simulated second; :mod:`gesturebot.rerunlog`).
    ``profile_dir``: each user runs under cProfile and leaves its profile there."""
    sc = scenario
    users = Population(sc["users"]["preset"], sc.seed, dict(sc["users"]["overrides"])).draw(
        sc["users"]["count"]
    )
    result = StudyResult(sc.name, sc.seed, len(users))
    parts: list[Path] = []
    if rerun is not None:
        rid = f"{sc.name}-seed{sc.seed}"
        parts = [Path(f"{rerun}.user{u + 1:02d}.part") for u in range(len(users))]
        tasks = [(run_user, (sc, user, u, None, (str(parts[u]), rid, rerun_depth_hz)))
                 for u, user in enumerate(users)]  # fmt: skip
    else:
        tasks = [(run_user, (sc, user, u)) for u, user in enumerate(users)]
    outs = pool_map(tasks, workers or available_workers(), progress, profile_dir)
    if rerun is not None:
        from ..rerunlog import merge_recordings

        merge_recordings(parts, rerun, rid)
    for u, out in enumerate(outs):
        assert out is not None
        result.commands += out["commands"]
        result.taught[u + 1] = out["taught"]
        result.user_lost += out["lost"]
        result.reacquired += out["reacquired"]
        result.collisions += out["collisions"]
        result.path_stops += out["path_stops"]
        result.everyday_seconds += out["everyday_seconds"]
        result.simulated_seconds += out["simulated"]
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        with (Path(out_dir) / "events.jsonl").open("w", encoding="utf-8") as log:
            for out in outs:
                log.write(out["log"])
    return result
