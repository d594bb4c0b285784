"""The ``gesturebot`` command line.

Subcommands:

``gesturebot demo``
    The recogniser on synthetic trajectories, following the paper's protocol (§V.A);
    prints every decision and the analogues of Table I, Table II and Fig. 4.
``gesturebot warmup``
    Compile the numba kernels into their cache, so later processes start at once.
``gesturebot bench``
    The DTW engine against dtaidistance, dtw-python and the plain kernel, on the same
    inputs (see :mod:`gesturebot.experiments.bench`).
``gesturebot bench-world``
    Simulated seconds per wall second of the PyBullet world
    (:mod:`gesturebot.experiments.bench_world`).
``gesturebot bench-ray``
    A sweep's throughput on a Ray cluster of 1 and 2 nodes
    (:func:`gesturebot.experiments.sweep.ray_node_scaling`).
``gesturebot picture``
    A PNG of the simulated scene and of the robot's depth image with the tracked
    skeletons (:mod:`gesturebot.sim.picture`).
``gesturebot users-table``
    The paper's Table II measured on simulated users (:mod:`gesturebot.experiments.users_table`).
``gesturebot run SCENARIO``
    A scenario end to end, with its report (:mod:`gesturebot.experiments.report`): the main job.
``gesturebot live --ros``
    The robot's node under ROS 1: openni_tracker's ``/tf`` in, ``Twist`` out
    (:mod:`gesturebot.hardware.ros1`; docs/hardware.md).
``gesturebot replay BAG``
    A recorded bag through the full loop, without ROS (:mod:`gesturebot.hardware.replay`).
``gesturebot record-take OUT``
    A simulated user teaching and commanding a gesture, as a skeleton recording or a bag.
``gesturebot bench-ros``
    CPU use of the ROS node at 30 Hz (:mod:`gesturebot.experiments.bench_ros`).
``gesturebot kill-test``
    The gesture library under repeated SIGKILL of its writer (:mod:`gesturebot.experiments.crash`).
``gesturebot writers-test``
    Several processes writing one library flat out: nothing lost, nobody starves, the
    longest wait for a turn (:mod:`gesturebot.experiments.crash`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__


def _band(text: str) -> int | None:
    """argparse type of a band: frames ≥ 0, or ``none``."""
    from .experiments.scenario import parse_band

    try:
        return parse_band(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _demo(args: argparse.Namespace) -> int:
    from .experiments.demo import run_demo

    result = run_demo(users=args.users, seed=args.seed, band=args.band, verbose=not args.quiet)
    return 0 if result.commands else 1


def _warmup(args: argparse.Namespace) -> int:
    import time

    from .recognition.engine import warm_up

    storages = ("float64", "float32") if args.all else ("float64",)
    start = time.perf_counter()

    def progress(step: str) -> None:
        if not args.quiet:
            print(f"  compiling (or loading from cache): {step}", flush=True)

    warm_up(storages, progress, job=args.job)
    if not args.quiet:
        print(f"kernels ready in {time.perf_counter() - start:.1f} s", flush=True)
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .experiments.bench import main_bench

    if args.queries < 1 or args.band < 0 or args.users < 1:
        raise SystemExit("gesturebot bench: --queries and --users must be ≥ 1, --band ≥ 0")
    try:
        args.api = tuple(tuple(int(v) for v in item.lower().split("x", 1))
                         for item in args.api.split(",") if item.strip())  # fmt: skip
    except ValueError:
        raise SystemExit(f"gesturebot bench: --api wants GESTURESxEXAMPLES items like "
                         f"1000x1, got {args.api!r}") from None  # fmt: skip
    if any(len(a) != 2 or min(a) < 1 or a[0] < 2 for a in args.api):
        raise SystemExit("gesturebot bench: --api needs ≥ 2 gestures and ≥ 1 example each")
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
        "--band", type=_band, default=10, help="Sakoe-Chiba half-width R in frames; none: no band"
    )
    demo.add_argument("--quiet", action="store_true", help="print only the summary")
    demo.set_defaults(func=_demo)

    warm = sub.add_parser(
        "warmup",
        help="compile the DTW kernels into numba's cache (a few seconds, once)",
        description="Compiles the kernels a job uses (on all cores), so that later "
        "processes load machine code instead of compiling it.",
    )
    warm.add_argument("--all", action="store_true", help="also the float32-storage kernels")
    warm.add_argument("--job", choices=("demo", "all"), default="all",
                      help="what to compile: demo = the paper's study and robot-sized "
                      "libraries (the reference kernel, ~2 s); all = also the batch engine "
                      "(default; both cores, ~15 s)")  # fmt: skip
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
    bench.add_argument("--api", default="1000x1,10x100",
                       help="libraries timed through Recognizer.classify, GESTURESxEXAMPLES "
                       "comma-separated (default 1000x1,10x100; '' for none)")  # fmt: skip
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
                       help="no occlusion: joints seen through anything")  # fmt: skip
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
    run.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                     help="override a scenario key, e.g. world.sway_deg=0 (repeat)")  # fmt: skip
    run.add_argument("--rerun", metavar="FILE.rrd",
                     help="also log the run for rerun's 3-D viewer (skeletons, robot, depth, "
                     "recognitions, events; open with `rerun FILE.rrd`)")  # fmt: skip
    run.add_argument("--profile", metavar="FILE.prof",
                     help="profile the run (every user's process added in) into FILE.prof "
                     "(pstats; open with `python -m pstats FILE.prof` or snakeviz)")  # fmt: skip
    run.add_argument(
        "--rerun-depth-hz",
        type=float,
        default=1.0,
        metavar="HZ",
        help="depth images per simulated second in the rerun log (default 1)",
    )
    run.set_defaults(func=_run)

    docs = sub.add_parser(
        "docs-figures",
        help="rebuild the pictures and tables the README and docs show, at the current code",
        description="Each job writes files under docs/img (and rewrites its table between "
        "markers in the Markdown); see gesturebot.docsfigures.",
    )
    docs.add_argument("--list", action="store_true", help="name the jobs and their files")
    docs.add_argument("--only", metavar="JOB[,JOB]", help="run only these jobs")
    docs.add_argument("--root", default=".", help="the repository root (default: here)")
    docs.set_defaults(func=_docs_figures)

    agents = sub.add_parser(
        "env-agents",
        help="returns of the example agents on the gymnasium environments, fixed seeds",
    )
    agents.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (default 3)")
    agents.set_defaults(func=_env_agents)
    benv = sub.add_parser("bench-env", help="steps per second of the gymnasium environments")
    benv.add_argument("--steps", type=int, default=600, help="steps per run (default 600)")
    benv.set_defaults(func=_bench_env)
    bray = sub.add_parser(
        "bench-ray", help="a sweep's throughput on a Ray cluster of 1 and 2 nodes",
        description="Starts a Ray cluster on this machine, one CPU per node (each node its "
        "own raylet and object store), and times one sweep cell (the paper's recogniser) "
        "over simulated novices of the paper's study on 1 node, then 2; prints acts per "
        "second and the speedup. Needs the sweep extra (ray).",
    )  # fmt: skip
    bray.add_argument("--users", type=int, default=10, help="simulated users (default 10)")
    bray.add_argument("--scenario", default="scenarios/paper_study.yaml",
                      help="the scenario (default scenarios/paper_study.yaml)")  # fmt: skip
    bray.add_argument("--nodes", default="1,2", help="cluster sizes, comma-separated (1,2)")
    bray.set_defaults(func=_bench_ray)

    live = sub.add_parser(
        "live",
        help="run on a real robot: the ROS 1 node (--ros) or the ROS 2 node over DDS (--ros2)",
        description="Reads the tracker's skeletons, runs the interaction loop with the "
        "gesture library on disk and publishes the behaviours' velocities. ROS 1: flags not "
        "given are read from the node's ~private parameters (same names, '_' for '-'), ROS "
        "remappings (name:=value) are passed to rospy. ROS 2: a Cyclone DDS participant "
        "with ROS 2's wire types, no ROS 2 install needed. See docs/hardware.md.",
    )
    which = live.add_mutually_exclusive_group(required=True)
    which.add_argument("--ros", action="store_true", help="the ROS 1 node (rospy)")
    which.add_argument("--ros2", action="store_true",
                       help="the ROS 2 node (Cyclone DDS; Humble or Jazzy peers)")  # fmt: skip
    live.add_argument("--library", help="gesture library file (default gestures.gbl)")
    live.add_argument("--camera-frame", help="openni_tracker's frame (openni_depth_frame)")
    live.add_argument("--not-mirrored", action="store_true",
                      help="the tracker names the user's own sides "
                      "(openni_tracker mirrors them)")  # fmt: skip
    live.add_argument("--cmd-topic",
                      help="Twist topic (ROS 1 default /cmd_vel_mux/input/navi, TurtleBot 2; "
                      "/cmd_vel for most other bases and the ROS 2 default)")  # fmt: skip
    live.add_argument("--odom-topic", help="nav_msgs/Odometry topic (default /odom; "
                      "'' dead-reckons from the commands, open loop)")  # fmt: skip
    live.add_argument("--ask", choices=("console", "topic"),
                      help="who names a taught gesture's behaviour (default: console at a "
                      "terminal, else the ~question/~answer topics)")  # fmt: skip
    live.add_argument("--answer-timeout", type=float, help="seconds to wait (default 60)")
    live.add_argument("--watchdog", type=float,
                      help="stop a behaviour when its user is unseen this long "
                      "(default 0.5 s)")  # fmt: skip
    live.add_argument("--no-watch-user", action="store_true",
                      help="let behaviours finish without seeing the user "
                      "(open floor only)")  # fmt: skip
    live.add_argument("--watch-turning", action="store_true",
                      help="watch behaviours that turn away from the user too (the paper's "
                      "four: they are then stopped when the user leaves the view)")  # fmt: skip
    live.add_argument("--no-recentre", action="store_true",
                      help="do not turn back to face the user after a behaviour")  # fmt: skip
    live.add_argument("--max-speed", type=float, help="m/s (default 0.7)")
    live.add_argument("--max-turn-rate", type=float, help="rad/s (default pi)")
    live.add_argument("--behaviours", help="behaviours offered, comma-separated (default all)")
    live.add_argument("--record", help="also write what the node sees and does to this bag")
    live.add_argument("--events", help="append every event as a JSON line to this file")
    live.add_argument("--node-name", default="gesturebot", help="ROS node name")
    ros2 = live.add_argument_group("ROS 2 only (--ros2)")
    ros2.add_argument("--skeletons", choices=("tf", "markers"), default="tf",
                      help="tf: openni_tracker's conventions on /tf (default); markers: the "
                      "Azure Kinect ROS driver's MarkerArray")  # fmt: skip
    ros2.add_argument(
        "--markers-topic",
        default="/body_tracking_data",
        help="the driver's MarkerArray topic (default /body_tracking_data)",
    )
    ros2.add_argument("--marker-axes", choices=("optical", "rep103"), default="optical",
                      help="axes of the markers' positions: optical (x right, y down, z "
                      "forward: the Azure driver's depth_camera_link, default) or "
                      "rep103")  # fmt: skip
    ros2.add_argument("--stamped", action="store_true",
                      help="publish geometry_msgs/TwistStamped (Jazzy's nav2 default) "
                      "instead of Twist")  # fmt: skip
    ros2.add_argument("--domain-id", type=int, help="DDS domain (default: $ROS_DOMAIN_ID, else 0)")
    ros2.add_argument("--distro", choices=("humble", "jazzy"), default="humble",
                      help="the peers' ROS 2 distribution: how the node announces itself "
                      "to `ros2 node list` (default humble)")  # fmt: skip
    from .hardware.settings import add_recognizer_options  # the standard library only

    add_recognizer_options(live, "Stored with a new library (the paper's defaults for any "
                           "not given). An existing library keeps its own: one built with "
                           "other values than those given (here or by --config) is refused "
                           "at start, exit status 2. Each is also a ~private parameter "
                           "(~band, ~max_examples, ...).")  # fmt: skip
    live.set_defaults(func=_live)

    replay = sub.add_parser(
        "replay",
        help="play a ROS bag of openni_tracker's /tf through the full loop (no ROS needed)",
        description="Runs the bag's skeletons through the controller, recogniser and "
        "behaviours on a dead-reckoned base, faster than real time; prints every event.",
    )
    replay.add_argument("bag", help="a ROS 1 .bag file or a ROS 2 bag directory")
    replay.add_argument("--library", help="start from this gesture library (read only)")
    add_recognizer_options(replay, "With --library, they must match the library's own "
                           "settings (else the replay is refused); without, the replay's "
                           "fresh recogniser is built with them.")  # fmt: skip
    replay.add_argument("--answer", action="append",
                        help="behaviour of the next taught gesture (repeatable; default: "
                        "the node's answers recorded in the bag)")  # fmt: skip
    replay.add_argument("--camera-frame", default="openni_depth_frame")
    replay.add_argument("--topic", default="/tf",
                        help="the skeletons' topic: /tf (openni_tracker), or a ROS 2 bag's "
                        "MarkerArray of the Azure Kinect driver (/body_tracking_data)")  # fmt: skip
    replay.add_argument(
        "--marker-axes",
        choices=("optical", "rep103"),
        default="optical",
        help="axes of a MarkerArray's positions (default optical)",
    )
    replay.add_argument("--events", help="write the events as JSON lines to this file")
    replay.add_argument("--twists", help="write the velocities sent as CSV to this file")
    replay.add_argument("--json", action="store_true", help="print a JSON summary")
    replay.add_argument("--quiet", action="store_true")
    replay.add_argument("--rerun", metavar="FILE.rrd",
                        help="also log the replay for rerun's 3-D viewer (skeletons in the "
                        "sensor frame, recognitions, events)")  # fmt: skip
    replay.set_defaults(func=_replay)

    take = sub.add_parser(
        "record-take",
        help="record a simulated user teaching then commanding a gesture (recording or bag)",
    )
    take.add_argument("out", help="*.jsonl (gesturebot-skeleton recording) or *.bag (ROS 1)")
    take.add_argument("--gesture", default="turn_back_and_forth")
    take.add_argument("--command-only", action="store_true", help="no teaching part")
    take.add_argument("--seed", type=int, default=0)
    take.add_argument("--tail", type=float, default=12.0, help="rest at the end (s)")
    take.set_defaults(func=_record_take)

    bros = sub.add_parser(
        "bench-ros",
        help="CPU use of the ROS node at 30 Hz, one tracked user, a 20-example library",
    )
    bros.add_argument("--seconds", type=float, default=20.0, help="measured seconds (20)")
    bros.add_argument(
        "--ros2",
        action="store_true",
        help="the ROS 2 node over Cyclone DDS instead (no ROS needed)",
    )
    bros.add_argument(
        "--markers",
        action="store_true",
        help="with --ros2: the Azure Kinect driver's MarkerArray instead of /tf",
    )
    bros.set_defaults(func=_bench_ros)

    kill = sub.add_parser(
        "kill-test",
        help="SIGKILL a process writing the gesture library, again and again; check nothing "
        "reported done is lost and the file stays sound",
    )
    kill.add_argument("--kills", type=int, default=200, help="SIGKILLs (default 200)")
    kill.add_argument("--seed", type=int, default=0)
    kill.add_argument("--folder", help="keep the library and journal here (default: a temp dir)")
    kill.set_defaults(func=_kill_test)

    share = sub.add_parser(
        "writers-test",
        help="several processes write one gesture library as fast as they can; check every "
        "write is there, turns come first come first served, and print each writer's "
        "longest wait",
    )
    share.add_argument(
        "--writers", type=_int_list, default=[2, 4], help="writer processes, e.g. 2,4 (default)"
    )
    share.add_argument("--writes", type=int, default=500, help="writes per writer (500)")
    share.add_argument("--take-in", type=_int_list, default=[500, 2000],
                       help="library sizes at which to time taking in another process's write "
                            "(default 500,2000; '' for none)")  # fmt: skip
    share.add_argument("--folder", help="keep the library and journals here (default: a temp dir)")
    share.set_defaults(func=_writers_test)

    fuzz = sub.add_parser(
        "fuzz",
        help="damaged skeleton streams through the robot's loop and damaged messages through "
        "the /tf and marker assemblers, from a fresh seed (printed); failing cases saved",
    )
    fuzz.add_argument("--seed", type=int, help="the campaign's seed (default: a fresh one, or "
                      "$GESTUREBOT_FUZZ_SEED)")  # fmt: skip
    fuzz.add_argument("--case", type=int, help="run only this case of the seed (a replay)")
    fuzz.add_argument("--frames", type=int,
                      help="stop after this many frames through the loop (default 100000; "
                      "with --minutes: no frame limit)")  # fmt: skip
    fuzz.add_argument("--minutes", type=float, help="stop after this long")
    fuzz.add_argument("--out", default="runs/fuzz",
                      help="folder for failing cases: fuzz-<seed>-<case>.npz")  # fmt: skip
    fuzz.set_defaults(func=_fuzz)

    drift = sub.add_parser(
        "drift",
        help="does online learning drift toward false positives with confusable gestures? "
        "(with and without the learning guard)",
    )
    drift.add_argument("--users", type=int, default=6, help="simulated novices (default 6)")
    drift.add_argument("--executions", type=int, default=16,
                       help="executions of each gesture per user (default 16)")  # fmt: skip
    drift.add_argument("--seed", type=int, default=0)
    drift.set_defaults(func=_drift)

    soak = sub.add_parser(
        "soak",
        help="24 simulated hours of the robot's loop with a population of users, faster than "
        "real time: outcomes, events, memory and library size per hour",
    )
    soak.add_argument("--hours", type=float, default=24.0, help="simulated hours (default 24)")
    soak.add_argument("--users", type=int, default=6, help="people using the robot (default 6)")
    soak.add_argument("--preset", default="novice", help="population preset (default novice)")
    soak.add_argument("--gap", type=float, default=20.0,
                      help="mean idle seconds between two visits (default 20)")  # fmt: skip
    soak.add_argument("--takes", type=int, default=3,
                      help="recorded takes per person and taught gesture (default 3)")  # fmt: skip
    soak.add_argument("--max-history", type=int, default=100,
                      help="set-aside examples kept per gesture (100; -1: all)")  # fmt: skip
    soak.add_argument("--learn-below", type=float, default=None,
                      help="online learning's guard (default: none, the paper's)")  # fmt: skip
    soak.add_argument("--library", help="the library file to use (default: a temporary one)")
    soak.add_argument("--seed", type=int, default=0)
    soak.add_argument("--json", help="also write every figure to this JSON file")
    soak.set_defaults(func=_soak)

    sweep = sub.add_parser(
        "sweep",
        help="a grid of recogniser variants (band, features, rule, preset, seeds) over a "
        "scenario's users, in parallel (local processes or Ray); one table",
    )
    sweep.add_argument("scenario", help="a scenario file: its users and protocol are swept")
    sweep.add_argument(
        "--band", default="10", help="Sakoe-Chiba R values, e.g. 5,10,15 (none: no band)"
    )
    sweep.add_argument("--features", default="paper",
                       help="feature sets, e.g. paper,body,arms")  # fmt: skip
    sweep.add_argument("--rule", action="append",
                       help="an acceptance rule, with parameters: margin:ratio=0.9 (repeat "
                       "for more; default: paper)")  # fmt: skip
    sweep.add_argument("--preset", help="population presets, e.g. novice,expert "
                       "(default: the scenario's)")  # fmt: skip
    sweep.add_argument("--learn-below", default="none",
                       help="online learning's guards, e.g. none,0.8 (none: the paper's, "
                       "every accepted input is learned)")  # fmt: skip
    sweep.add_argument("--cut", default="detectors",
                       help="how segments are cut: detectors (the robot's pose detectors and "
                       "recorder, default), scripted (at the performed segment: a "
                       "diagnostic), or both: detectors,scripted")  # fmt: skip
    sweep.add_argument("--seeds", help="seeds, e.g. 0,1,2 (default: the scenario's)")
    sweep.add_argument("--users", type=int, help="users per population (default: scenario's)")
    sweep.add_argument("--workers", type=int, help="local processes (default: all cores)")
    sweep.add_argument("--ray", help="run on Ray: a cluster address, or 'local'")
    sweep.add_argument("--cache", help="keep recorded sessions here and reuse them")
    sweep.add_argument("--config", action="append",
                       help="another named configuration beside paper, recommended and "
                       "jackknife (always shown): NAME or LABEL:setting=value;…")  # fmt: skip
    sweep.add_argument("--no-named", action="store_true",
                       help="without the three named configurations (the grid and --config "
                       "only)")  # fmt: skip
    sweep.add_argument("--out", help="folder for sweep.md and sweep.json")
    sweep.set_defaults(func=_sweep)

    lib = sub.add_parser(
        "library",
        help="a robot's gesture memory: list, show how close gestures are, forget, undo, "
        "export to and import from JSON",
        description="Read or change a gesture library file (docs/recognition.md, 'Managing "
        "a robot's memory'). list, show and export open it read-only; forget and undo ask "
        "first (--yes to skip); import fills a new or empty library only.",
    )
    lib.add_argument("path", help="the library file (e.g. gestures.gbl)")
    acts = lib.add_subparsers(dest="action", metavar="ACTION", required=True)
    acts.add_parser("list", help="settings and gestures with their example counts")
    acts.add_parser("show", help="list, and J between every pair of demonstrations")
    forget = acts.add_parser("forget", help="remove a gesture and all its examples")
    forget.add_argument("label", help="the gesture to forget")
    undo = acts.add_parser("undo", help="take back the most recently learned example")
    for p in (forget, undo):
        p.add_argument("--yes", action="store_true", help="do it without asking")
    export = acts.add_parser("export", help="write the memory as portable JSON")
    export.add_argument("file", help="the JSON file to write")
    imp = acts.add_parser("import", help="read a JSON export into a new or empty library")
    imp.add_argument("file", help="the JSON file to read")
    lib.set_defaults(func=_library)

    ev = sub.add_parser(
        "evaluate",
        help="recognisers on recorded takes of people (a folder, or a scenario's simulated "
        "people): one-shot, stream with and without learning (and with an oracle teacher), "
        "the paper's protocol",
    )
    what = ev.add_mutually_exclusive_group(required=True)
    what.add_argument("folder", nargs="?", help="a folder of takes (docs/recordings.md)")
    what.add_argument("--scenario", help="evaluate a scenario's simulated people instead")
    ev.add_argument("--preset", help="with --scenario: population presets, e.g. novice,expert")
    ev.add_argument("--seeds", help="with --scenario: seeds, e.g. 0,1 (default: the scenario's)")
    ev.add_argument("--cache", help="with --scenario: keep recorded sessions here")
    ev.add_argument("--workers", type=int, default=1, help="with --scenario: processes")
    ev.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                    help="with --scenario: override a scenario key, e.g. tracker.noise=false "
                    "or 'users.overrides={jitter: 0}' (repeat; part of the cache's "
                    "key)")  # fmt: skip
    ev.add_argument("--config", action="append",
                    help="another configuration beside paper, recommended and jackknife: a "
                    "name, or label:setting=value;setting=value (e.g. "
                    "'bv:features=body_velocity;rule=calibrated:factor=1,ratio=0.9')")  # fmt: skip
    ev.add_argument("--protocol", help="protocols, e.g. one-shot,stream (default: one-shot, "
                    "stream, paper; ceiling — every other take of the person stored — only "
                    "when named)")  # fmt: skip
    ev.add_argument("--seed", type=int, default=0, help="seed of the stream's order")
    ev.add_argument("--order", choices=("first", "drawn"), default="first",
                    help="the stream's order: first (the first take of each gesture taught, "
                    "the rest shuffled; default) or drawn (the taught take drawn too, "
                    "numpy's default_rng([seed, person's index]): the real takes' README "
                    "order, docs/real.md)")  # fmt: skip
    ev.add_argument("--strict", action="store_true",
                    help="refuse to evaluate when any file is damaged or unlabelled")  # fmt: skip
    ev.add_argument("--out", default="runs/evaluate", help="folder for report.md, report.json "
                    "and the figures")  # fmt: skip
    ev.set_defaults(func=_evaluate)
    return parser


def _fuzz(args: argparse.Namespace) -> int:
    from .experiments.fuzz import main_fuzz

    return main_fuzz(args)


def _library(args: argparse.Namespace) -> int:
    from .experiments.library_tool import main_library

    return main_library(args)


def _evaluate(args: argparse.Namespace) -> int:
    from .experiments.evaluate import main_evaluate

    return main_evaluate(args)


def _sweep(args: argparse.Namespace) -> int:
    from .experiments.scenario import ScenarioError
    from .experiments.sweep import main_sweep

    args.rule = args.rule or ["paper"]
    try:
        return main_sweep(args)
    except KeyError as exc:
        raise SystemExit(f"gesturebot sweep: {exc.args[0]}") from None
    except (ScenarioError, ValueError, RuntimeError) as exc:
        raise SystemExit(f"gesturebot sweep: {exc}") from None


def _soak(args: argparse.Namespace) -> int:
    from .experiments.soak import main_soak
    from .sim.users import PRESETS

    if args.preset not in PRESETS:
        raise SystemExit(f"gesturebot soak: unknown preset {args.preset!r}; known: "
                         f"{', '.join(PRESETS)}")  # fmt: skip
    try:
        return main_soak(args)
    except ValueError as exc:
        raise SystemExit(f"gesturebot soak: {exc}") from None


def _drift(args: argparse.Namespace) -> int:
    from .experiments.drift import main_drift

    if args.users < 1 or args.executions < 2:
        raise SystemExit("gesturebot drift: --users must be ≥ 1, --executions ≥ 2")
    return main_drift(args)


def _kill_test(args: argparse.Namespace) -> int:
    from .experiments.crash import main_kill_test

    if args.kills < 1:
        raise SystemExit("gesturebot kill-test: --kills must be ≥ 1")
    return main_kill_test(args)


def _int_list(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not a comma-separated list of integers: {text!r}"
        ) from None


def _writers_test(args: argparse.Namespace) -> int:
    from .experiments.crash import main_writers_test

    if args.writes < 1 or min(args.writers, default=1) < 1:
        raise SystemExit("gesturebot writers-test: --writes and every --writers must be ≥ 1")
    if min(args.take_in, default=5) < 5:
        raise SystemExit("gesturebot writers-test: every --take-in size must be ≥ 5")
    return main_writers_test(args)


def _live(args: argparse.Namespace) -> int:
    if args.ros2:
        from .hardware.ros2 import main_live_ros2

        return main_live_ros2(args)
    from .hardware.ros1 import main_live

    return main_live(args)


def _replay(args: argparse.Namespace) -> int:
    from .hardware.replay import main_replay
    from .recognition import LibraryError

    try:
        return main_replay(args)
    except (FileNotFoundError, ValueError, LibraryError) as exc:  # settings refused among them
        raise SystemExit(f"gesturebot replay: {exc}") from None


def _record_take(args: argparse.Namespace) -> int:
    from .sim.gestures import GESTURES
    from .sim.takes import COMMAND, TEACH_AND_COMMAND, protocol_take

    if args.gesture not in GESTURES:
        raise SystemExit(f"gesturebot record-take: unknown gesture {args.gesture!r}; known: "
                         f"{', '.join(GESTURES)}")  # fmt: skip
    steps = (COMMAND if args.command_only else TEACH_AND_COMMAND)(args.gesture, args.tail)
    frames = protocol_take(steps, seed=args.seed).frames
    out = Path(args.out)
    if out.suffix == ".bag":
        from .sensing.rosbag import write_tf_bag

        write_tf_bag(out, frames)
    else:
        from .sensing.recording import SkeletonWriter

        with SkeletonWriter(out, source=f"gesturebot record-take {args.gesture}") as w:
            w.frames(frames)
    print(f"wrote {out}: {len(frames)} frames, {frames[-1].stamp:.1f} s")
    return 0


def _bench_ros(args: argparse.Namespace) -> int:
    if args.ros2:
        from .experiments.bench_ros import main_bench_ros2

        return main_bench_ros2(args)
    from .experiments.bench_ros import main_bench_ros

    return main_bench_ros(args)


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


def _bench_ray(args: argparse.Namespace) -> int:
    from .experiments.scenario import ScenarioError, load_scenario
    from .experiments.sweep import ray_node_scaling

    try:
        nodes = [int(n) for n in args.nodes.split(",") if n.strip()]
    except ValueError:
        raise SystemExit(f"gesturebot bench-ray: --nodes wants numbers like 1,2, got "
                         f"{args.nodes!r}") from None  # fmt: skip
    if args.users < 1 or not nodes or min(nodes) < 1:
        raise SystemExit("gesturebot bench-ray: --users and every --nodes size must be ≥ 1")
    try:
        scenario = load_scenario(args.scenario)
        print(
            f"gesturebot bench-ray: {args.users} users of {args.scenario}, one sweep cell, "
            f"on Ray clusters of {', '.join(map(str, nodes))} node(s) of 1 CPU",
            flush=True,
        )
        ray_node_scaling(scenario, args.users, nodes, out=sys.stdout)
    except (ScenarioError, RuntimeError, ValueError, OSError) as exc:
        raise SystemExit(f"gesturebot bench-ray: {exc}") from None
    return 0


def _run(args: argparse.Namespace) -> int:
    from .experiments.report import main_run

    if args.seed is not None and args.seed < 0:
        raise SystemExit("gesturebot run: --seed must be ≥ 0")
    if args.users is not None and args.users < 1:
        raise SystemExit("gesturebot run: --users must be ≥ 1")
    if args.workers is not None and args.workers < 1:
        raise SystemExit("gesturebot run: --workers must be ≥ 1")
    return main_run(args)


def _users_table(args: argparse.Namespace) -> int:
    from .experiments.users_table import main_users_table
    from .sim.users import PRESETS

    if args.preset not in PRESETS:
        raise SystemExit(f"gesturebot users-table: unknown preset {args.preset!r}; "
                         f"known: {', '.join(PRESETS)}")  # fmt: skip
    if args.users < 1 or args.probes < 1 or args.seed < 0:
        raise SystemExit("gesturebot users-table: --users and --probes must be ≥ 1, --seed ≥ 0")
    return main_users_table(args)


def _bench_world(args: argparse.Namespace) -> int:
    from .experiments.bench_world import main_world_bench

    if not (args.seconds > 0) or args.repeats < 1 or args.seed < 0:
        raise SystemExit("gesturebot bench-world: --seconds must be > 0, --repeats ≥ 1, "
                         "--seed ≥ 0")  # fmt: skip
    return main_world_bench(args)


def _docs_figures(args: argparse.Namespace) -> int:
    from .docsfigures import main_docs_figures

    return main_docs_figures(args)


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
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = [a for a in argv if ":=" in a]  # ROS remappings and _params, for rospy
    args = parser.parse_args([a for a in argv if ":=" not in a])
    args.ros_args = ["gesturebot", *ros_args]
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    users = getattr(args, "users", 1)
    if users is not None and users < 1:
        parser.error("--users must be at least 1")
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
