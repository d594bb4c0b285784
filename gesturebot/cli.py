"""The ``gesturebot`` command line.

Subcommands:

``gesturebot demo``
    The recogniser on synthetic trajectories, following the paper's protocol (§V.A);
    prints every decision and the analogues of Table I, Table II and Fig. 4.
``gesturebot warmup``
    Compile the numba kernels into their cache, so later processes start at once.
``gesturebot bench``
    The DTW engine against dtaidistance, dtw-python and the plain kernel, on the same
    inputs (see :mod:`gesturebot.bench`).
``gesturebot bench-world``
    Simulated seconds per wall second of the PyBullet world (:mod:`gesturebot.sim.bench`).
``gesturebot picture``
    A PNG of the simulated scene and of the robot's depth image with the tracked
    skeletons (:mod:`gesturebot.sim.picture`).
``gesturebot users-table``
    The paper's Table II measured on simulated users (:mod:`gesturebot.sim.table`).
``gesturebot run SCENARIO``
    A scenario end to end, with its report (:mod:`gesturebot.sim.report`): the main job.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__


def _demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    band = None if args.band < 0 else args.band
    result = run_demo(users=args.users, seed=args.seed, band=band, verbose=not args.quiet)
    return 0 if result.commands else 1


def _warmup(args: argparse.Namespace) -> int:
    import time

    from .recognition.engine import warm_up

    storages = ("float64", "float32") if args.all else ("float64",)
    start = time.perf_counter()

    def progress(step: str) -> None:
        if not args.quiet:
            print(f"  compiling (or loading from cache): {step}", flush=True)

    warm_up(storages, progress)
    if not args.quiet:
        print(f"kernels ready in {time.perf_counter() - start:.1f} s", flush=True)
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .bench import main_bench

    if args.queries < 1 or args.band < 0 or args.users < 1:
        raise SystemExit("gesturebot bench: --queries and --users must be ≥ 1, --band ≥ 0")
    return main_bench(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gesturebot",
        description="Testbed for mobile robots that learn dynamic hand gestures online.",
    )
    parser.add_argument("--version", action="version", version=f"gesturebot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    demo = sub.add_parser(
        "demo",
        help="the recogniser on synthetic gestures, following the paper's protocol",
        description=(
            "Each synthetic user teaches the paper's four gestures once and gives 16 "
            "commands; prints the decisions and Table I / Table II / Fig. 4 analogues."
        ),
    )
    demo.add_argument("--users", type=int, default=10, help="number of users (default 10)")
    demo.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    demo.add_argument(
        "--band", type=int, default=10, help="Sakoe-Chiba half-width R in frames; -1: none"
    )
    demo.add_argument("--quiet", action="store_true", help="print only the summary")
    demo.set_defaults(func=_demo)

    warm = sub.add_parser(
        "warmup",
        help="compile the DTW kernels into numba's cache (a few seconds, once)",
        description="Compiles every kernel a search can use, so that later processes load "
        "machine code instead of compiling it.",
    )
    warm.add_argument("--all", action="store_true", help="also the float32-storage kernels")
    warm.add_argument("--quiet", action="store_true")
    warm.set_defaults(func=_warmup)

    bench = sub.add_parser(
        "bench",
        help="time the DTW engine against its peers on the same inputs",
        description="Times this engine, dtaidistance, dtw-python and the plain kernel per "
        "library size; checks they agree on the nearest template; prints pruning, cells/s "
        "and startup figures.",
    )
    bench.add_argument(
        "--sizes", default="10,100,1000,10000", help="library sizes, comma-separated"
    )
    bench.add_argument("--queries", type=int, default=20, help="queries per case (default 20)")
    bench.add_argument("--band", type=int, default=10, help="Sakoe-Chiba R (default 10)")
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--users", type=int, default=200,
                       help="simulated users in the realistic library (default 200)")  # fmt: skip
    bench.add_argument("--dtw-python-max", type=int, default=100,
                       help="time dtw-python on at most this many templates, scale up")  # fmt: skip
    bench.add_argument("--no-startup", action="store_true", help="skip the startup timing")
    bench.add_argument("--interleave", action="store_true",
                       help="time the methods round-robin per query (caches and threads "
                       "disturbed, as for sparse queries) instead of back to back")  # fmt: skip
    bench.add_argument("--json", help="also write the figures to this JSON file")
    bench.set_defaults(func=_bench)

    world = sub.add_parser(
        "bench-world",
        help="simulated seconds per wall second of the PyBullet world",
        description="Robot, one humanoid and the skeleton tracker at 30 Hz, with depth "
        "rendered at 160x120 and 320x240 and without rendering; prints simulated seconds "
        "per wall second against the goals (5x, 50x).",
    )
    world.add_argument("--seconds", type=float, default=10.0,
                       help="simulated seconds per run (default 10)")  # fmt: skip
    world.add_argument("--repeats", type=int, default=3,
                       help="runs per case, the fastest is kept (default 3)")  # fmt: skip
    world.add_argument("--seed", type=int, default=0)
    world.set_defaults(func=_bench_world)

    picture = sub.add_parser(
        "picture",
        help="write a PNG of the simulated scene and the robot's depth image with skeletons",
        description="A third-person view of a scene (robot, two people, an occluding box) "
        "beside the robot's depth image with the tracked skeletons drawn over it.",
    )
    picture.add_argument("--out", default="docs/img/world.png", help="PNG to write")
    picture.add_argument("--seed", type=int, default=0)
    picture.add_argument("--gestures", action="store_true",
                         help="instead: the paper's four gestures as a strip of frames "
                         "(docs/img/gestures.png) and the tracked 6-D hand trajectories "
                         "(docs/img/trajectories.png)")  # fmt: skip
    picture.set_defaults(func=_picture)

    table = sub.add_parser(
        "users-table",
        help="the paper's Table II (mean J) measured on simulated users through the tracker",
        description="Each user teaches the paper's four gestures once and performs each "
        "several times more in front of the simulated robot; prints the mean J of every "
        "execution against every template beside the paper's Table II.",
    )
    table.add_argument("--users", type=int, default=10, help="users (default 10)")
    table.add_argument("--preset", default="novice", help="user preset (default novice)")
    table.add_argument("--probes", type=int, default=4, help="executions per gesture (4)")
    table.add_argument("--seed", type=int, default=0)
    table.add_argument("--no-render", dest="render", action="store_false",
                       help="tracker from geometry (no depth rendering, no occlusion)")  # fmt: skip
    table.set_defaults(func=_users_table)

    run = sub.add_parser(
        "run",
        help="run a scenario headless (e.g. scenarios/paper_study.yaml) and write its report",
        description="Simulated users teach and command the simulated robot as the scenario "
        "says; writes report.json, report.md, fig4.png, table2.png and events.jsonl, and "
        "prints Table I and Table II beside the paper's.",
    )
    run.add_argument("scenario", help="a scenario file (YAML), e.g. scenarios/paper_study.yaml")
    run.add_argument("--out", help="report folder (default runs/<scenario name>)")
    run.add_argument("--seed", type=int, help="override the scenario's seed")
    run.add_argument("--users", type=int, help="override the number of users")
    run.add_argument("--workers", type=int, help="processes (default: all cores)")
    run.set_defaults(func=_run)

    agents = sub.add_parser(
        "env-agents",
        help="returns of the example agents on the gymnasium environments, fixed seeds",
    )
    agents.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (default 3)")
    agents.set_defaults(func=_env_agents)
    benv = sub.add_parser("bench-env", help="steps per second of the gymnasium environments")
    benv.add_argument("--steps", type=int, default=600, help="steps per run (default 600)")
    benv.set_defaults(func=_bench_env)
    return parser


def _env_agents(args: argparse.Namespace) -> int:
    from .envs.agents import main_env_agents

    if args.seeds < 1:
        raise SystemExit("gesturebot env-agents: --seeds must be ≥ 1")
    return main_env_agents(args)


def _bench_env(args: argparse.Namespace) -> int:
    from .envs.agents import main_bench_env

    if args.steps < 1:
        raise SystemExit("gesturebot bench-env: --steps must be ≥ 1")
    return main_bench_env(args)


def _run(args: argparse.Namespace) -> int:
    from .sim.report import main_run

    if args.seed is not None and args.seed < 0:
        raise SystemExit("gesturebot run: --seed must be ≥ 0")
    if args.users is not None and args.users < 1:
        raise SystemExit("gesturebot run: --users must be ≥ 1")
    if args.workers is not None and args.workers < 1:
        raise SystemExit("gesturebot run: --workers must be ≥ 1")
    return main_run(args)


def _users_table(args: argparse.Namespace) -> int:
    from .sim.table import main_users_table
    from .sim.users import PRESETS

    if args.preset not in PRESETS:
        raise SystemExit(f"gesturebot users-table: unknown preset {args.preset!r}; "
                         f"known: {', '.join(PRESETS)}")  # fmt: skip
    if args.users < 1 or args.probes < 1 or args.seed < 0:
        raise SystemExit("gesturebot users-table: --users and --probes must be ≥ 1, --seed ≥ 0")
    return main_users_table(args)


def _bench_world(args: argparse.Namespace) -> int:
    from .sim.bench import main_world_bench

    if not (args.seconds > 0) or args.repeats < 1 or args.seed < 0:
        raise SystemExit("gesturebot bench-world: --seconds must be > 0, --repeats ≥ 1, "
                         "--seed ≥ 0")  # fmt: skip
    return main_world_bench(args)


def _picture(args: argparse.Namespace) -> int:
    from .sim.picture import scene_picture

    if args.seed < 0:
        raise SystemExit("gesturebot picture: --seed must be ≥ 0")
    if args.gestures:
        from .sim.picture import gesture_pictures

        folder = Path(args.out).parent if args.out != "docs/img/world.png" else Path("docs/img")
        paths = gesture_pictures(folder / "gestures.png", folder / "trajectories.png", args.seed)
        print("wrote " + " and ".join(str(p) for p in paths))
        return 0
    path = scene_picture(args.out, seed=args.seed)
    print(f"wrote {path}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gesturebot`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    users = getattr(args, "users", 1)
    if users is not None and users < 1:
        parser.error("--users must be at least 1")
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
