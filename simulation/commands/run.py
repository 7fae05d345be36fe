"""``chainscout run SCENARIO``: run one mission from a YAML file or a built-in scenario name."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

SUMMARY_ROWS = (
    ("status", "status", "{}"),
    ("simulated time", "sim_time_s", "{:.1f} s"),
    ("wall time", "wall_time_s", "{:.1f} s"),
    ("real-time factor", "realtime_factor", "{:.1f}x"),
    ("collisions", "collisions", "{}"),
    ("  moving, active", "contacts_active", "{}"),
    ("  moving, passive", "contacts_passive", "{}"),
    ("min time to collision", "min_time_to_collision_s", "{:.2f} s"),
    ("explored fraction", "explored_fraction", "{:.3f}"),
    ("coverage fraction", "coverage_fraction", "{:.3f}"),
    ("LOS-link fraction", "los_link_fraction", "{:.3f}"),
    ("formation error RMS", "formation_error_rms_m", "{:.3f} m"),
    ("smoothness cost", "smoothness_cost", "{:.3f}"),
    ("EKF error RMS", "ekf_error_rms_m", "{:.3f} m"),
    ("tracking error RMS", "tracking_error_rms_m", "{:.3f} m"),
)


def add_mission_options(p: argparse.ArgumentParser, default_out: str) -> None:
    """Options shared by ``run`` and ``demo``."""
    p.add_argument("--controller", choices=("dwa", "dwa-classic", "mpc"), help="local controller")
    p.add_argument("--follower", choices=("lyapunov", "lqr", "mpc"), help="follower controller")
    p.add_argument("--localisation", choices=("ekf", "truth"), help="relative poses: EKF or truth")
    p.add_argument("--seed", type=int, help="run seed (default: the scenario's)")
    p.add_argument("--out", default=default_out, help=f"output folder (default: {default_out})")
    p.add_argument("--no-animation", action="store_true", help="skip animation.gif")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def register(sub) -> None:
    p = sub.add_parser("run", help="run a mission scenario (YAML file or built-in name)")
    p.add_argument(
        "scenario", help="scenario YAML file or built-in name (see `chainscout scenarios`)"
    )
    add_mission_options(p, default_out="mission-output")
    p.set_defaults(func=main)


def execute(scenario, args: argparse.Namespace) -> int:
    """Run ``scenario`` with the CLI options, write the outputs, print the summary."""
    from chainscout.simulation.mission import Mission

    if args.seed is not None and args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    m = Mission(
        scenario,
        controller=args.controller,
        follower=args.follower,
        localisation=args.localisation,
        seed=args.seed,
        record_frames=not args.no_animation,
    )
    m.reset()
    if not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        with tqdm(total=round(m.scenario.sim.max_time / m.dt), unit="step", leave=False) as bar:
            m.run(on_step=lambda _info: bar.update(1))
    else:
        m.run()
    files = m.write_outputs(Path(args.out), animation=not args.no_animation)
    summary = m.summary()
    if args.json:
        print(json.dumps({**summary, "outputs": {k: str(v) for k, v in files.items()}}))
    else:
        print(format_summary(summary))
        print("outputs: " + ", ".join(str(v) for v in files.values()))
    return 0


def format_summary(s: dict) -> str:
    """The summary as an aligned text table (team rows then per-robot rows)."""
    lines = [
        f"mission {s.get('scenario')}  (seed {s.get('seed')}, {s.get('controller')} / "
        f"{s.get('follower')} / {s.get('localisation')}, {s.get('n_robots')} robots)"
    ]
    for label, key, fmt in SUMMARY_ROWS:
        v = s.get(key)
        lines.append(f"  {label:<22} {'-' if v is None else fmt.format(v)}")
    lines.append("  robot  role      path m  smooth   clear m  stop s  reason")
    for r in s.get("robots", []):
        st = r.get("stop_time_s")
        lines.append(
            f"  {r['robot']:>5}  {r['role']:<8} {r['path_length_m']:7.2f} {r['smoothness_cost']:7.3f}"
            f" {r['min_clearance_m']:8.3f} {'-' if st is None else f'{st:6.1f}':>7}  "
            f"{r.get('stop_reason') or '-'}"
        )
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    from chainscout.simulation.scenario import resolve_scenario

    return execute(resolve_scenario(args.scenario), args)
