"""bench_ros.py's realtime figures: the graph at a control rate beside the minimal loop, at a priority."""
from __future__ import annotations

import argparse
from pathlib import Path
import statistics
import subprocess
import sys

from pam_sim.nodes.pacing import MAX_CATCH_UP
from probe.graph import number, run_graph
from probe.minimal import minimal_loop
from probe.trees import tree_config, tree_environment


def fifo_granted(priority: int) -> tuple[bool, str]:
    """Whether a process of this user gets SCHED_FIFO ``priority`` as a node asks for it, and the node's message.

    Tried in a child process with the nodes' own request (:func:`pam_interfaces.runtime.scheduling.request_fifo`).
    """
    probe = ("from pam_interfaces.runtime.scheduling import request_fifo\n"
             f"outcome = request_fifo({priority})\nprint(outcome.message)\nraise SystemExit(not outcome.granted)")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    lines = done.stdout.strip().splitlines() or done.stderr.strip().splitlines() or ["no output"]
    return done.returncode == 0, lines[-1]


def share(part: float, whole: float) -> float:
    """Return 1 - part / whole, NaN where ``whole`` is 0 or missing (a run that reported no period)."""
    return 1.0 - part / whole if whole > 0 else float("nan")


def realtime_run(args: argparse.Namespace, seconds: float, env: dict | None = None,
                 config: Path | None = None) -> tuple[dict, dict]:
    """One realtime graph at ``--jitter-rate`` for ``seconds`` (``pam-arm record`` beside it unless ``--no-record``).

    The last diagnostics values of the simulator and of the controller (``config``: default ``--config``).
    """
    import tempfile

    with tempfile.TemporaryDirectory(prefix="bench_ros_") as tmp:
        reports, _ = run_graph(
            config or args.config, "realtime", seconds,
            {name: {"control_rate_hz": args.jitter_rate, "realtime_priority": args.realtime_priority}
             for name in ("sim_node", "controller_node", "trajectory_node")},
            timeout_s=60 + 2 * seconds, env=env, record=None if args.no_record else Path(tmp) / "bag")
    return (reports["simulator"][-1] if reports["simulator"] else {},
            reports["controller"][-1] if reports["controller"] else {})


def realtime(args: argparse.Namespace, label: str = "") -> None:
    """Print the figures of the realtime graph and of the minimal loop at the same rate for the same time.

    ``label`` goes before the rate in every figure's name (a run at another priority). With ``--ab``,
    ``--ab-runs`` shorter realtime runs of the other tree alternated with as many of this one's.
    """
    rate = f"{label}{args.jitter_rate:g}hz"
    last, ctrl = realtime_run(args, args.jitter_s)
    print(f"BENCH ros.realtime_{label}priority {args.realtime_priority} (SCHED_FIFO priority requested; 0 = normal)")
    print(f"BENCH ros.realtime_{label}recorder {0 if args.no_record else 1} (pam-arm record beside the graph)")
    for key in ("jitter_p50_us", "jitter_p99_us", "jitter_max_us"):
        print(f"BENCH ros.realtime_{rate}_{key} {number(last, key):.6g} us")
    print(f"BENCH ros.realtime_{rate}_ticks {number(last, 'ticks'):.6g} ticks")
    print(f"BENCH ros.realtime_{rate}_lost_periods {number(last, 'lost_periods'):.6g} periods")
    print(f"BENCH ros.realtime_{rate}_answered_fraction {number(ctrl, 'answered_fraction'):.4g} ratio "
          "(periods the controller answered from that period's state; target >= 0.99)")
    periods, ticks = number(last, "steps"), number(last, "ticks")
    print(f"BENCH ros.realtime_{rate}_periods_without_own_state {share(ticks, periods):.4g} fraction "
          "(1 - ticks / periods: a late tick applies several periods and publishes one state)")
    print(f"BENCH ros.realtime_{rate}_states_not_taken {share(number(ctrl, 'states'), ticks):.4g} fraction "
          "(1 - states the controller took / ticks: replaced in its depth-1 reader first)")
    floor = minimal_loop(args.jitter_rate, args.jitter_s, args.realtime_priority, MAX_CATCH_UP)
    for key in ("jitter_p50_us", "jitter_p99_us", "jitter_max_us"):
        print(f"BENCH ros.minimal_loop_{rate}_{key} {floor[key]:.6g} us (no project code)")
    print(f"BENCH ros.minimal_loop_{rate}_periods_beyond_catch_up {floor['periods_beyond_catch_up']:.6g} periods "
          f"(its gaps' whole periods beyond {MAX_CATCH_UP}: what the simulator's catch-up would lose to them)")
    print(f"BENCH ros.minimal_loop_{rate}_answered_fraction {floor['answered_fraction']:.4g} ratio "
          "(pings the echo answered over the periods, no project code: the controller's figure on a bare pair)")
    ratio = number(last, "jitter_p99_us") / floor["jitter_p99_us"]
    print(f"BENCH ros.realtime_{rate}_jitter_p99_over_minimal {ratio:.4g} ratio (target <= 2)")
    if args.ab:
        env, seconds = tree_environment(args.ab.resolve()), min(args.jitter_s, 20.0)
        runs: dict[str, list[tuple[dict, dict]]] = {"a": [], "b": []}
        for i in range(2 * args.ab_runs):
            side = "b" if i % 2 == 0 else "a"
            runs[side].append(realtime_run(args, seconds, env, tree_config(args.ab.resolve(), args.config))
                              if side == "b" else realtime_run(args, seconds))
        for side, results in runs.items():
            for key, source in (("jitter_p99_us", 0), ("lost_periods", 0), ("answered_fraction", 1)):
                value = statistics.median(number(r[source], key) for r in results)
                print(f"BENCH ros.realtime_{rate}_this_vs_tree_{side}_{key} {value:.6g} (median of {len(results)} "
                      f"{seconds:g} s runs, alternated)")
