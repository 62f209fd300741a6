"""``hrc experiment {paper,robustness,calibrate} --out DIR``: reproduce the paper's experiments in simulation.

The logic lives in hrc/experiments/ (pure functions returning data); this module parses options,
writes the files (results.json, trace.csv, figure.png) and prints a table. docs/EXPERIMENTS.md.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from core.admittance import MODELS
from core.params import paper_preset
from core.units import MM_PER_M
from hrc import argcheck
from hrc.experiments import calibrate, io, paper, plots, readings, robustness
from sim import profiles
from sim.operator import OperatorParams
from sim.plant import PlantParams

PERCENT = 100.0
TABLE_WIDTH = 140


def _models(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in MODELS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"models must be a comma list of {', '.join(MODELS)}; got {text!r}")
    return names


def _floats(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a comma list of numbers, got {text!r}") from None
    if not vals or not all(math.isfinite(v) and v > 0 for v in vals) or list(vals) != sorted(set(vals)):
        raise argparse.ArgumentTypeError(f"expected increasing positive numbers, got {text!r}")
    return vals


def _common(p: argparse.ArgumentParser, models: bool = True) -> None:
    p.add_argument("--out", type=Path, required=True, help="output directory (created if missing)")
    if models:
        p.add_argument(
            "--models",
            type=_models,
            default=MODELS,
            help=f"comma list of models (default: {','.join(MODELS)})",
        )
    p.add_argument(
        "--discretisation",
        choices=("euler", "zoh"),
        default="euler",
        help="the paper's Euler form (default) or the exact zero-order hold",
    )


NONNEG = argcheck.number(0.0)  # a stiffness, damping, lag, noise or time: finite, >= 0
POSITIVE = argcheck.number(0.0, lo_open=True)  # a mass, distance or duration: finite, > 0


def _closed_loop_options(p: argparse.ArgumentParser) -> None:
    arm, robot = robustness.STIFF_ARM, PlantParams()
    p.add_argument("--k-h", type=NONNEG, default=arm.k_h, help=f"operator arm stiffness, N/m ({arm.k_h:g})")
    p.add_argument("--b-h", type=NONNEG, default=arm.b_h, help=f"operator arm damping, N s/m ({arm.b_h:g})")
    p.add_argument("--m-h", type=POSITIVE, default=arm.m_h, help=f"operator hand mass, kg ({arm.m_h:g})")
    p.add_argument(
        "--delay-cycles",
        type=argcheck.number(0, 1000, "cycles", integer=True),
        default=robot.delay_cycles,
        help=f"robot tracking delay, cycles ({robot.delay_cycles})",
    )
    p.add_argument("--tau", type=NONNEG, default=robot.tau, help=f"robot tracking lag, s ({robot.tau:g})")
    p.add_argument(
        "--distance", type=POSITIVE, default=robustness.DragTask().distance, help="drag distance, m (0.3)"
    )
    p.add_argument("--move-s", type=POSITIVE, default=robustness.DragTask().move_s,
                   help="drag duration, s (2)")
    p.add_argument("--noise", type=NONNEG, default=0.0, help="sensor force noise std, N (0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (0)")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``experiment`` and its three sub-commands to the ``hrc`` parser."""
    exp = subparsers.add_parser(
        "experiment", help="reproduce the paper's experiments in simulation", description=__doc__
    )
    sub = exp.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)

    p = sub.add_parser("paper", help="Fig. 8: the three models on one scripted force (open loop)")
    _common(p)
    d = profiles.fig8.__defaults__ or ()
    names = profiles.fig8.__code__.co_varnames[: len(d)]
    defaults = dict(zip(names, d, strict=True))
    p.add_argument(
        "--peak-force",
        "--peak",
        dest="peak",
        type=argcheck.number(-1e4, 1e4, "N"),
        default=defaults["peak"],
        help=f"push force of the profile, N ({defaults['peak']:g}); also the reverse push unless --reverse",
    )
    for flag, key, unit in (
        ("--ramp", "ramp", "s"),
        ("--hold", "hold", "s"),
        ("--pause", "pause", "s"),
        ("--reverse-ramp", "reverse_ramp", "s"),
        ("--reverse-duration", "reverse_duration", "s"),
    ):
        p.add_argument(
            flag, type=NONNEG, default=defaults[key], help=f"profile {key}, {unit} ({defaults[key]:g})"
        )
    p.add_argument("--reverse", type=argcheck.number(-1e4, 1e4, "N"), default=None,
                   help="reverse push, N (default: the peak force)")
    p.add_argument(
        "--v-stop",
        type=POSITIVE,
        default=paper.metrics.V_STOP,
        help=f"speed below which the robot counts as stopped, m/s ({paper.metrics.V_STOP:g})",
    )
    p.add_argument(
        "--readings",
        action="store_true",
        help="also run other readings of the reference model (Wu et al. 2021) and compare stop times",
    )
    p.set_defaults(func=cmd_paper)

    p = sub.add_parser("robustness", help="Fig. 11: unstable initial coefficients, closed-loop operator")
    _common(p)
    p.add_argument(
        "--stiffness",
        type=_floats,
        default=None,
        help="comma list of operator arm stiffnesses to sweep, N/m (e.g. 100,300,1000,2000; default: --k-h)",
    )
    p.add_argument(
        "--preset",
        choices=tuple(robustness.PRESETS),
        default="unstable",
        help="initial coefficients: the paper's unstable ones (default) or Table 1",
    )
    _closed_loop_options(p)
    p.set_defaults(func=cmd_robustness)

    p = sub.add_parser("calibrate", help="Fig. 4/7: computed stable/unstable map of (b, m/b), fixed model")
    _common(p, models=False)
    _closed_loop_options(p)
    p.add_argument(
        "--fine", action="store_true", help="25 x 25 log-spaced grid instead of 7 x 7 (about 13x longer)"
    )
    p.add_argument("--b", type=_floats, default=None, help="comma list of dampings to sweep, N s/m")
    p.add_argument("--ratio", type=_floats, default=None, help="comma list of m/b to sweep, s")
    axis = paper_preset("proposed").axes[0]
    p.add_argument("--b-d", type=POSITIVE, default=axis.b_d, help=f"operating point damping ({axis.b_d:g})")
    p.add_argument("--m-d", type=POSITIVE, default=axis.m_d, help=f"operating point mass ({axis.m_d:g})")
    p.add_argument(
        "--margin",
        type=NONNEG,
        default=calibrate.MARGIN,
        help=f"required m/b margin above the line ({calibrate.MARGIN:g})",
    )
    p.set_defaults(func=cmd_calibrate)


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{x * PERCENT:+.1f} %"


def _num(x: float | None, scale: float = 1.0, fmt: str = ".3f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x * scale, fmt)


def _out(args: argparse.Namespace) -> Path:
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    return out


def _console() -> Console:
    """A console wide enough for the tables even when the output is a pipe or a file."""
    return Console(width=max(Console().width, TABLE_WIDTH))


def cmd_paper(args: argparse.Namespace) -> int:
    """Run the Fig. 8 comparison and write results.json, trace.csv, figure.png."""
    console = _console()
    out = _out(args)
    prof = profiles.fig8(
        peak=args.peak,
        ramp=args.ramp,
        hold=args.hold,
        pause=args.pause,
        reverse=args.peak if args.reverse is None else args.reverse,
        reverse_ramp=args.reverse_ramp,
        reverse_duration=args.reverse_duration,
    )
    result, traces = paper.run(args.models, args.discretisation, prof, args.v_stop)
    if args.readings:
        result["reference_readings"] = readings.compare(args.peak, args.pause, args.discretisation)
    io.write_json(out / "results.json", result)
    io.write_traces(out / "trace.csv", traces)
    plots.paper_figure(out / "figure.png", traces, profiles.phases(prof))

    table = Table(title=f"Fig. 8, open loop, {args.discretisation}, push {args.peak:g} N")
    for col in (
        "model",
        "accel mean |v| [m/s]",
        "drag end v [m/s]",
        "stop time [s]",
        "coast [m]",
        "reversal mean |v| [m/s]",
        "reversal rise [s]",
    ):
        table.add_column(col, justify="right")
    for name, m in result["models"].items():
        table.add_row(
            name,
            _num(m["accel_mean_speed_mps"], fmt=".4f"),
            _num(m["constant_end_speed_mps"]),
            _num(m["stop_time_s"], fmt=".2f"),
            _num(m["stop_distance_m"]),
            _num(m["reversal_mean_speed_mps"], fmt=".4f"),
            _num(m["reversal_rise_time_s"], fmt=".2f"),
        )
    console.print(table)
    claims = Table(title="The paper's claims for its model beside ours (relative changes; metrics: "
                         "docs/EXPERIMENTS.md)")
    for col in ("claim", "comparison", "paper", "ours", "metric"):
        claims.add_column(col, overflow="fold")
    for c in result["claims"]:
        claims.add_row(c["name"], c["comparison"], _pct(c["paper"]), _pct(c["ours"]), c["metric"])
    console.print(claims)
    if result.get("project_models"):
        own = Table(title="The project's own models on the same metrics (the paper claims nothing "
                          "about them)")
        for col in ("metric", "comparison", "ours"):
            own.add_column(col, overflow="fold")
        for c in result["project_models"]:
            own.add_row(c["name"], c["comparison"], _pct(c["ours"]))
        console.print(own)
    if args.readings:
        rd = result["reference_readings"]
        alt = Table(title="Readings of the reference model (docs/EXPERIMENTS.md)")
        for col in ("reading", "drag end v [m/s]", "stop time [s]", "proposed's stop saving"):
            alt.add_column(col, justify="right")
        for name, r in rd["readings"].items():
            alt.add_row(
                name,
                _num(r["constant_end_speed_mps"]),
                _num(r["stop_time_s"], fmt=".2f"),
                _pct(r["proposed_stop_saving"]),
            )
        console.print(alt)
    console.print(f"wrote {out / 'results.json'}, {out / 'trace.csv'}, {out / 'figure.png'}")
    return 0


def _operator(args: argparse.Namespace) -> OperatorParams:
    return OperatorParams(m_h=args.m_h, k_h=args.k_h, b_h=args.b_h)


def _plant(args: argparse.Namespace) -> PlantParams:
    return PlantParams(delay_cycles=args.delay_cycles, tau=args.tau)


def _task(args: argparse.Namespace) -> robustness.DragTask:
    return robustness.DragTask(distance=args.distance, move_s=args.move_s)


def _robustness_table(k_h: float, args: argparse.Namespace, per_model: dict, ranking: list[str]) -> Table:
    table = Table(
        title=f"Robustness from the {args.preset} coefficients, operator k_h = {k_h:g} N/m, "
        f"delay {args.delay_cycles} cycles + lag {args.tau:g} s"
    )
    for col in (
        "model",
        "tremble p2p [mm/s]",
        "tremble RMS [mm/s]",
        "peak [Hz]",
        "trembles",
        "diverged",
        "sway [mm/s]",
        "max |v| [m/s]",
        "end error [mm]",
        "completed",
        "b range [N s/m]",
        "m range [kg]",
    ):
        table.add_column(col, justify="right")
    for name, m in per_model.items():
        table.add_row(
            name,
            _num(m["tremble_p2p_mps"], MM_PER_M, ".1f"),
            _num(m["tremble_index_mps"], MM_PER_M, ".1f"),
            _num(m["dominant_hz"], fmt=".1f"),
            "yes" if m["trembles"] else "no",
            "yes" if m["diverged"] else "no",
            _num(m["sway_rms_mps"], MM_PER_M, ".0f"),
            _num(m["max_speed_mps"], fmt=".2f"),
            _num(m["end_error_m"], MM_PER_M, ".0f"),
            "yes" if m["completed"] else "no",
            f"{m['b_min']:.0f}-{m['b_max']:.0f}",
            f"{m['m_min']:.0f}-{m['m_max']:.0f}",
        )
    table.caption = f"most trembling first: {', '.join(ranking)}"
    return table


def cmd_robustness(args: argparse.Namespace) -> int:
    """Run the closed-loop robustness test (at one or several arm stiffnesses) and write the files.

    One stiffness: results.json, trace.csv, figure.png. Several: results.json and, per stiffness K,
    trace-kK.csv and figure-kK.png. results.json always carries the flat list ``runs``.
    """
    console = _console()
    out = _out(args)
    stiffnesses = args.stiffness or (args.k_h,)
    result, traces = robustness.stiffness_sweep(
        stiffnesses,
        args.models,
        args.discretisation,
        args.preset,
        _task(args),
        _operator(args),
        _plant(args),
        args.noise,
        args.seed,
    )
    single = len(stiffnesses) == 1
    if single:
        only = result["by_stiffness"][f"{stiffnesses[0]:g}"]
        result["models"] = only["models"]
        result["most_trembling_first"] = only["most_trembling_first"]
    io.write_json(out / "results.json", result)
    written = [out / "results.json"]
    for k in stiffnesses:
        per = result["by_stiffness"][f"{k:g}"]
        csv_path = out / ("trace.csv" if single else f"trace-k{k:g}.csv")
        png_path = out / ("figure.png" if single else f"figure-k{k:g}.png")
        io.write_traces(csv_path, traces[k], closed=True)
        plots.robustness_figure(png_path, traces[k], per["models"], k_h=k)
        written += [csv_path, png_path]
        console.print(_robustness_table(k, args, per["models"], per["most_trembling_first"]))
    if not single:
        summary = Table(title="Tremble p2p [mm/s] (2-20 Hz band of the measured velocity), max mass [kg]")
        summary.add_column("model")
        for k in stiffnesses:
            summary.add_column(f"{k:g} N/m", justify="right")
        for name in args.models:
            cells = []
            for k in stiffnesses:
                run = next(r for r in result["runs"] if r["model"] == name and r["stiffness_n_per_m"] == k)
                div = ", diverged" if run["diverged"] else ""
                cells.append(f"{run['tremble_p2p_mm_s']:.1f} ({run['max_mass_kg']:.0f} kg{div})")
            summary.add_row(name, *cells)
        console.print(summary)
    console.print(f"wrote {', '.join(str(w) for w in written)}")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Sweep (b, m/b) with the fixed model, write results.json and the calibration figure."""
    console = _console()
    out = _out(args)
    if args.fine:
        bs, rs = calibrate.fine_grid()
    else:
        bs, rs = calibrate.COARSE_B, calibrate.COARSE_RATIO
    bs = args.b or bs
    rs = args.ratio or rs
    with Progress(
        TextColumn("calibrating"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    ) as bar:
        task = bar.add_task("sweep", total=len(bs) * len(rs))
        cal = calibrate.sweep(
            bs,
            rs,
            args.discretisation,
            _task(args),
            _operator(args),
            _plant(args),
            progress=lambda done, total: bar.update(task, completed=done),
            noise_n=args.noise,
            seed=args.seed,
        )
    base = paper_preset("proposed", args.discretisation).axes[0]
    try:
        axis = type(base)(
            **{
                **{f: getattr(base, f) for f in base.__struct_fields__},
                "b_d": args.b_d,
                "m_d": args.m_d,
                "b_min": min(base.b_min, args.b_d),
                "b_max": max(base.b_max, args.b_d),
            }
        )
    except ValueError as exc:
        console.print(f"[red]bad operating point: {exc}[/red]")
        return 2
    band = calibrate.suggest_band(cal, axis, args.margin)
    cal["suggestion"] = band
    io.write_json(out / "results.json", cal)
    xs = np.geomspace(axis.b_d, max(bs[-1], axis.b_d), 100)
    ys = np.array([calibrate.decel_ratio(float(b), axis) for b in xs])
    plots.calibration_figure(out / "figure.png", cal, band, (xs, ys))

    table = Table(title="Trembling map (x = trembles, . = stable); rows m/b [s], columns b [N s/m]")
    table.add_column("m/b \\ b", justify="right")
    for b in bs:
        table.add_column(f"{b:g}", justify="center")
    shaky = cal["trembles"]
    for i in reversed(range(len(rs))):
        table.add_row(f"{rs[i]:.3g}", *["x" if shaky[i][j] else "." for j in range(len(bs))])
    console.print(table)
    line = "; ".join(f"b {b:g} N s/m: {calibrate.line_words(r, max(rs))}"
                     for b, r in zip(bs, cal["line"], strict=True))
    console.print(f"calibration line m/b(b): {line}")
    op = band["operating_point"]
    if band["ok"]:
        console.print(
            f"operating point b_d = {op['b_d']:g}, m_d = {op['m_d']:g} (m/b = {op['ratio']:.3g} s): "
            f"suggested \\[b_min, b_max] = \\[{band['b_min']:.0f}, {band['b_max']:.0f}] N s/m "
            f"(margin {band['margin']:.0%})"
        )
    else:
        console.print(
            f"[yellow]operating point b_d = {op['b_d']:g}, m_d = {op['m_d']:g}: {band['reason']}[/yellow]"
        )
    console.print(f"wrote {out / 'results.json'}, {out / 'figure.png'}")
    return 0
