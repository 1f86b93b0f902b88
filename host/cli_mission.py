"""``daftc run``, ``daftc demo``, ``daftc replay`` and ``daftc plot``."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Any

from host.calibrate.file import load_lab_calibration
from host.calibrate.model import Calibration
from host.cli_config import duration_seconds
from host.config import LabConfig, load_lab_config, parse_lab_config
from host.runtime.mission import MissionOptions, run_mission
from host.runtime.outcome import EXIT_CODES

EXIT_EPILOG = (
    "exit status: 0 completed (every tick ran on fresh data within bounds), "
    f"{EXIT_CODES['degraded']} degraded (the mission ran to its end, but a deadline passed without a "
    "tick, the link was lost and resumed, a robot was unreachable, a robot's measurements were stale "
    "or it reported E-STOP latched), "
    f"{EXIT_CODES['aborted']} aborted (link lost with on_link_loss: abort, Ctrl-C/SIGTERM, or an error "
    "during the mission; summary.json is still written), 2 the start failed (bad input, no gateway; "
    "nothing is written).  summary.json's outcome and reasons say which and why."
)

DEMO_CONFIG = Path(__file__).with_name("demo.yaml")
SCENARIOS = ("partial_fault", "severe_fault", "fault_free", "lossy_link",
             # the safety filter's (docs/safety.md §7); each carries its own controller section
             "excluded_in_path", "formations_crossing", "partial_fault_turn", "dead_motor_spin")


class _Status:
    """One screen of live status on a terminal (redrawn in place), one line per second elsewhere."""

    def __init__(self, stream: Any = None) -> None:
        self.stream = sys.stdout if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.lines = 0

    def __call__(self, t: float, text: str) -> None:
        head, _, rest = text.partition(" | ")
        rows = [f"mission {head}", *rest.split(" | ")]
        if self.tty:
            if self.lines:
                self.stream.write(f"\x1b[{self.lines}F")
            for row in rows:
                self.stream.write(f"\x1b[2K{row}\n")
            self.lines = len(rows)
        else:
            self.stream.write(f"[{head.strip()}] " + "; ".join(rows[1:]) + "\n")
        self.stream.flush()


def _terminate_as_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def _print_link(link: dict[str, Any]) -> None:
    losses = link.get("losses", [])
    parts = []
    for loss in losses:
        end = f"{loss['end_s']:.2f} s" if loss["end_s"] is not None else "end"
        parts.append(f"LINK LOST {loss['detected_s']:.2f} s - {end} ({loss['reason']})")
    estops = link.get("estop_attempts", [])
    sent = sum(1 for e in estops if e["ok"])
    print(f"link: {len(losses)} loss(es), {link.get('reconnects', 0)} reconnect(s), "
          f"{link.get('serial_errors', 0)} serial errors received, "
          f"{link.get('serial_errors_at_gateway', 0)} at the gateway, "
          f"{link.get('gateway_resets', 0)} gateway reset(s); E-STOP {sent}/{len(estops)} sent")
    for p in parts:
        print(f"  {p}")


def _print_summary(summary: dict[str, Any], out: Path | None, plots: bool = True,
                   period_s: float | None = None) -> None:
    outcome = summary.get("outcome", "completed" if summary.get("completed") else "degraded")
    print(f"\nscenario {summary['scenario'] or '-'}: outcome {outcome} (exit {EXIT_CODES[outcome]})")
    for reason in summary.get("reasons", []):
        print(f"  {reason['code']}: {reason['text']}")
    print(f"{'robot':>5} {'detected at':>12} {'isolated':>9} {'zeta_hat':>9} {'severity':>9} {'excluded':>9} "
          f"{'reach':>11} {'at start':>13}")
    for r in summary["robots"]:
        det = f"{r['fault_detected_at_s']:.2f} s" if r["fault_detected_at_s"] is not None else "-"
        z = f"{r['zeta_hat']:.3f}" if r["zeta_hat"] is not None else "-"
        reach = r.get("reachability", "reachable")
        if r.get("unreachable_intervals") and reach == "reachable":
            reach = "was unreach"
        start = r.get("at_start", "ok") + (" (re-armed)" if r.get("rearmed") else "")
        print(
            f"{r['id']:>5} {det:>12} {r['isolated'] or '-':>9} {z:>9} {r['severity']:>9} "
            f"{r['excluded']!s:>9} {reach:>11} {start:>13}"
        )
    team, loop = summary["team"], summary["loop"]
    print(
        f"formation error rms {team['formation_error_rms_m'] * 1e3:.1f} mm, max "
        f"{team['formation_error_max_m'] * 1e3:.1f} mm; {loop['ticks']} ticks, "
        f"compute p50 {loop['tick_compute_p50_ms']:.2f} ms p99 {loop['tick_compute_p99_ms']:.2f} ms"
    )
    for line in _loop_timing_lines(loop, period_s):
        print(line)
    if loop.get("clock") == "wall":
        rt = loop["realtime"]
        sched = f"SCHED_FIFO {rt['priority']}" if rt["priority"] else "normal scheduling"
        pinned = f", CPUs {rt['cpus']}" if rt["cpus"] else ""
        print(f"loop: {sched}{pinned}, memory {'locked' if rt['memory_locked'] else 'not locked'}; "
              f"{loop['skipped_slots']} deadlines skipped")
    for slow in loop.get("slow_ticks", [])[:5] if loop.get("clock") != "lockstep" else []:
        os_view = ""
        if "cpu_ms" in slow:
            os_view = (f": CPU {slow['cpu_ms']:.1f} ms, waited {slow['wait_ms']:.1f} ms, "
                       f"lost {slow['lost_ms']:.1f} ms, "
                       f"{slow['minor_faults'] + slow['major_faults']} page faults")
        print(f"  slow tick {slow['k']}: {slow['ms']:.1f} ms{os_view}")
    if "link" in summary:
        _print_link(summary["link"])
    if out is not None:
        if plots:
            print(f"wrote {out}/log.mcap, {out}/summary.json and the figures in {out}/")
        else:
            print(f"wrote {out}/log.mcap and {out}/summary.json")


def _loop_timing_lines(loop: dict[str, Any], period_s: float | None = None) -> list[str]:
    """What the loop's compute times mean, for the clock the mission ran on.

    In lockstep the simulated clock waits for the controller, so a tick whose compute took longer
    than the period missed no deadline: it only says this machine would not have kept up in real
    time.  In wall-clock time such a tick is an overrun (a late command)."""
    over, ticks = int(loop.get("overruns", 0)), int(loop.get("ticks", 0))
    budget = f"the {period_s * 1e3:g} ms period" if period_s else "the tick period"
    if loop.get("clock") != "lockstep":
        return [f"{over} overruns (ticks whose compute took longer than {budget})"] if over else []
    if not over:
        return [f"compute within {budget} on every tick (lockstep: simulated time, no deadline to miss)"]
    return [
        f"compute over {budget} on {over} of {ticks} ticks: not a missed deadline (lockstep: the "
        "simulated clock waits for the controller); it says whether this machine would keep up in "
        "real time.",
        "  A first run after set-up is slower (Python compiles and caches every module's bytecode, "
        "the OS reads the libraries from disk), and so is a loaded machine; rerun to see this "
        "machine's figure.",
    ]


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """Atomically: a reader sees the old file or the whole new one."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def _key_file(cfg: LabConfig, config: str | None) -> Path | None:
    """The lab's auth.keys (issue 15), relative to the config file; None: no key file."""
    if not cfg.auth.keys:
        return None
    p = Path(cfg.auth.keys)
    return p if p.is_absolute() or config is None else Path(config).parent / p


def _mission(cfg: LabConfig, text: str, port: str, args: argparse.Namespace, scenario: str,
             stream_tick_timeout_s: float = 2.0, checks: dict[str, Any] | None = None,
             calibration: Calibration | None = None) -> int:
    out: Path | None = Path(args.out) if args.out else None
    log_path = out / "log.mcap" if out is not None else None  # the mission creates out once started
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    started = time.monotonic()
    ports = ", ".join(g.port for g in cfg.gateways)
    where = port if not cfg.gateways else f"{len(cfg.gateways)} gateways ({ports})"
    print(
        f"daftc: {len(cfg.robots)} robots on {where} ({args.clock} clock), "
        f"{args.duration if args.duration else cfg.loop.duration_s:g} s mission"
    )
    result = run_mission(
        MissionOptions(
            config=cfg,
            key_file=_key_file(cfg, getattr(args, "config", None)),
            config_text=text,
            port=port,
            clock=args.clock,
            duration_s=args.duration,
            log_path=log_path,
            figures_dir=out if out is not None and not args.no_plots else None,
            scenario=scenario,
            on_progress=_Status(),
            on_warning=lambda note: print(f"daftc: warning: {note}", file=sys.stderr),
            stream_tick_timeout_s=stream_tick_timeout_s,
            metadata={} if checks is None else {"checks": checks["text"]},
            calibration=calibration,
            writer_ahead=getattr(args, "writer_ahead", None),
        )
    )
    summary = result.summary
    if checks is not None:
        summary["checks"] = checks
    summary["wall_time_s"] = round(time.monotonic() - started, 3)
    plots = not args.no_plots and summary["loop"]["ticks"] > 0
    if out is not None:
        _write_json(out / "summary.json", summary)
        if plots:
            if result.figures is not None:  # drawn by the log writer while summary.json was written
                failed = result.figures().failed
            else:
                from host.plots import plot_log

                failed = plot_log(log_path, out).failed  # type: ignore[arg-type]
            for name, why in failed.items():
                print(f"daftc: could not draw {name}.png: {why}", file=sys.stderr)
    _print_summary(summary, out, plots=plots, period_s=cfg.loop.period_s)
    return EXIT_CODES[summary["outcome"]]


def _no_gateway_hint(port: str) -> str:
    return (
        f"no gateway answers on {port}: is it plugged in (ls /dev/ttyUSB* /dev/ttyACM*), the right "
        f"port, and flashed (daftc flash gateway --port {port})?  Without hardware, "
        "--port sim://partial_fault runs the mission on the in-process emulator, or start "
        "'daftc sim --scenario partial_fault' in another shell and pass the pty it prints as --port."
    )


def _run(args: argparse.Namespace) -> int:
    from host.link.errors import NoGatewayError, TransportError

    cfg = load_lab_config(args.config)
    text = Path(args.config).read_text(encoding="utf-8")
    # the lab's calibration: (daftc calibrate): read before anything moves, a bad file stops here
    calibration = load_lab_calibration(args.config, cfg.calibration, cfg.controller.robot.r,
                                       tuple(cfg.robots))
    if calibration is not None:
        missing = [r for r in cfg.robots if r not in calibration.robots]
        print(f"daftc: calibration {calibration.source} ({calibration.date})"
              + (f"; robots {missing} not in it: nominal model" if missing else ""))
    if cfg.gateways and args.port:
        from host.errors import ConfigError

        raise ConfigError("gateways", f"--port {args.port} and a gateways: section: the gateways' ports "
                          "are in the lab file (drop --port)")
    port = args.port or cfg.gateway.port
    scenario = port.partition("://")[2].partition("?")[0] if port.startswith("sim://") else ""
    from host.cli_check import before_run

    try:
        checks = before_run(cfg, port, args.clock, args.skip_checks, _key_file(cfg, args.config))
        if checks is None:
            return 2  # refused to start: the failed checks are named on stderr, nothing is written
        return _mission(cfg, text, port, args, scenario, checks=checks, calibration=calibration)
    except (TransportError, NoGatewayError) as exc:
        if port.startswith("sim://"):
            raise
        raise type(exc)(f"{exc}\n  {_no_gateway_hint(port)}") from exc


def _build_firmware() -> None:
    """``make -C firmware`` and ``make -C firmware/simavr`` (quick when nothing changed)."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    for target in ("firmware", "firmware/simavr"):
        print(f"daftc: make -C {target}")
        done = subprocess.run(
            ["make", "-s", "-C", str(root / target)], capture_output=True, text=True, check=False
        )
        if done.returncode != 0:
            from host.errors import HostError

            raise HostError(f"make -C {target} failed:\n{done.stdout}{done.stderr}")


def _demo(args: argparse.Namespace) -> int:
    from sim_robot.scenario import load_scenario

    text = DEMO_CONFIG.read_text(encoding="utf-8")
    cfg = parse_lab_config(text, str(DEMO_CONFIG))
    scenario = args.scenario
    name = Path(scenario).stem
    if args.out is None:
        args.out = str(Path("out") / f"demo-{name}{'-firmware' if args.firmware else ''}")
    loaded = load_scenario(scenario)
    if loaded.controller is not None:  # the scenario's own controller settings, over the demo's
        text = scenario_config_text(text, loaded.controller, [r.address for r in loaded.robots])
        cfg = parse_lab_config(text, f"{DEMO_CONFIG} + {loaded.source}: controller")
    if args.duration is None:
        args.duration = loaded.duration or cfg.loop.duration_s
    args.clock = "lockstep"
    if not args.firmware:
        port = f"sim://{scenario}" + (f"?seed={args.seed}" if args.seed is not None else "")
        return _mission(cfg, text, port, args, name)
    # the real gateway and robot firmware in simavr, its robots' wheels driven by sim_robot's physics
    from sim_robot.fil import Serving

    _build_firmware()
    with Serving(loaded, seed=args.seed, clock="lockstep") as fw:
        # simavr runs the binaries 2-3x slower than real time, more on a loaded machine: a tick of
        # its lockstep gateway may take seconds of wall time without the gateway being gone
        return _mission(cfg, text, fw.pty, args, f"{name} (firmware in the loop)", stream_tick_timeout_s=10.0)


def scenario_config_text(text: str, controller: dict[str, Any], robots: list[int]) -> str:
    """The demo configuration with a scenario's ``controller`` section merged over its own (key by
    key, nested mappings recursively) and the scenario's robots as the team."""
    import yaml

    def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
        out = dict(base)
        for k, v in over.items():
            out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
        return out

    data = yaml.safe_load(text) or {}
    data["controller"] = merge(data.get("controller") or {}, controller)
    data["robots"] = robots
    return yaml.safe_dump(data, sort_keys=False)


def _replay(args: argparse.Namespace) -> int:
    from host.replay import describe, replay

    result = replay(args.log)
    for line in describe(args.log, result):
        print(line)
    return 0 if result.full else 1


def _plot(args: argparse.Namespace) -> int:
    from host.plots import plot_log

    out = Path(args.out) if args.out else Path(args.log).parent
    result = plot_log(args.log, out)
    for p in result.written:
        print(p)
    for name, why in result.failed.items():
        print(f"daftc plot: could not draw {name}.png: {why}", file=sys.stderr)
    if not result.complete:
        print(f"daftc plot: warning: {result.log_end}; the figures stop at log time "
              f"{result.last_time_s or 0.0:.2f} s", file=sys.stderr)
    return 0 if result.ok else 1


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", metavar="DIR", help="write DIR/log.mcap, DIR/summary.json and DIR/*.png")
    p.add_argument(
        "--duration", type=duration_seconds, metavar="S",
        help="mission length in seconds (overrides the config)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    r = sub.add_parser(
        "run",
        help="run the lab mission on a gateway (hardware, daftc sim, or sim://)",
        description="Run the mission of a lab configuration.  Ctrl-C, a lost gateway link or any "
        "error sends E-STOP to every robot before exit.",
        epilog=EXIT_EPILOG,
    )
    r.add_argument(
        "--config", required=True, metavar="FILE", help="lab configuration, e.g. configs/lab4.yaml"
    )
    r.add_argument(
        "--port",
        metavar="URL",
        help="gateway port: /dev/ttyUSB0, a pty path, socket://HOST:PORT, "
        "or sim://SCENARIO (overrides gateway.port)",
    )
    r.add_argument(
        "--clock",
        choices=("auto", "lockstep", "wall"),
        default="auto",
        help="auto: lockstep for sim://, wall otherwise; lockstep against daftc sim (not --realtime)",
    )
    r.add_argument("--skip-checks", action="store_true",
                   help="arm without the checks.before_run pre-arm checks (logged in the run log and "
                   "summary.json)")
    _common(r)
    r.set_defaults(func=_run)

    d = sub.add_parser(
        "demo",
        help="the 4-robot mission on the emulator, in lockstep (the main job)",
        description="Run the paper's four-robot mission on the in-process emulator and write "
        "the log, the figures and summary.json.",
        epilog=EXIT_EPILOG,
    )
    d.add_argument(
        "--scenario",
        default="partial_fault",
        metavar="NAME|FILE",
        help=f"a shipped scenario ({', '.join(SCENARIOS)}) or a scenario file (default partial_fault)",
    )
    d.add_argument("--seed", type=int, help="override the scenario's seed")
    d.add_argument(
        "--firmware",
        action="store_true",
        help="run the real gateway and robot firmware (.elf) in simavr instead of the emulator "
        "(builds them first; about 2-3x slower than real time)",
    )
    _common(d)
    d.set_defaults(func=_demo, out=None)

    rp = sub.add_parser(
        "replay",
        help="re-run the controller on a log and check it reproduces the decisions",
        description="Re-run the estimators and controllers on a recorded run log (every CRC "
        "checked) and say how many of the mission's ticks it covered.  Exit 0: the log is "
        "complete and every recorded decision is reproduced bit-exactly; 1: a mismatch, or the "
        "log is incomplete (cut short, no summary, ticks missing: not a full replay); 2: the log "
        "is damaged, unreadable or holds nothing to replay.",
    )
    rp.add_argument("log", metavar="LOG", help="a log.mcap written by daftc run or daftc demo")
    rp.set_defaults(func=_replay)

    pl = sub.add_parser(
        "plot",
        help="draw the paper's figures from a log as PNG files",
        description="Draw trajectories, probabilities, θ̂/ζ̂, wheel speeds, formation error "
        "and link statistics from a run log (every CRC checked first; each PNG written "
        "atomically).  Exit 0: every figure written from a complete log; 1: figures written, "
        "but the log is cut short or some figure could not be drawn (named on stderr); 2: "
        "nothing written: the log is damaged, unreadable or holds nothing to plot.",
    )
    pl.add_argument("log", metavar="LOG", help="a log.mcap written by daftc run or daftc demo")
    pl.add_argument("--out", metavar="DIR", help="where to write the PNGs (default: beside the log)")
    pl.set_defaults(func=_plot)
