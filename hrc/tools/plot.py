"""``hrc plot FILE``: the paper's Fig. 8 view of a recording (force, velocity, displacement, b_v, m_v).

Reads an MCAP recording, whole or cut short by a kill (the records before the cut are used, as in
``services.recorder salvage``), and draws against time, for one axis: the measured force (Wrench,
sensor frame), the commanded velocity and the displacement (MotionCommand.delta summed; also the
robot's pose relative to its first sample when RobotState was recorded), the adaptive damping b_v
and mass m_v, with the controller's intention phases shaded (paper section 2.1).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common.messages import Intention
from core.frames import increment_between
from core.units import NS_PER_S
from core.vectors import AXES

ROTATIONAL = 3  # axes from index 3 on are rotations

PHASE_COLOURS: dict[Intention, str] = {
    Intention.QUIESCENCE: "#dddddd",
    Intention.ACCELERATION: "#b7e4c7",
    Intention.DECELERATION: "#ffd6a5",
    Intention.STOPPING: "#ffadad",
}


@dataclass
class Series:
    """Time series of one axis pulled out of a recording (times in ns since the epoch)."""

    force_t: list[int] = field(default_factory=list)
    force: list[float] = field(default_factory=list)
    cmd_t: list[int] = field(default_factory=list)
    velocity: list[float] = field(default_factory=list)
    delta: list[float] = field(default_factory=list)
    b_v: list[float] = field(default_factory=list)
    m_v: list[float] = field(default_factory=list)
    intention: list[int] = field(default_factory=list)
    pose_t: list[int] = field(default_factory=list)
    pose: list[float] = field(default_factory=list)


def _num(v: object) -> float:
    """A recorded number (JSON null stands for a non-finite value) as a float."""
    return float(v) if isinstance(v, (int, float)) else float("nan")


def extract(messages: Iterable[tuple[str, bytes, int]], axis: int) -> Series:
    """Pick one axis out of (schema name, JSON data, publish time ns) records. The robot's pose on
    a rotation axis (rx ry rz, base frame, as the commands are) is its rotation about that base axis
    since the first pose (core.frames.increment_between), not KUKA's A B C, which turn about z y x."""
    s = Series()
    first: list[float] = []  # the first pose's A B C (rad)
    for name, data, t in messages:
        if name == "hrc.Wrench":
            m = json.loads(data)
            vec = m["force"] if axis < ROTATIONAL else m["torque"]
            if m.get("valid", True):
                s.force_t.append(t)
                s.force.append(_num(vec[axis % ROTATIONAL]))
        elif name == "hrc.MotionCommand":
            m = json.loads(data)
            s.cmd_t.append(t)
            s.velocity.append(_num(m["velocity"][axis]))
            s.delta.append(_num(m["delta"][axis]))
            s.b_v.append(_num(m.get("b_v", [0.0] * 6)[axis]))
            s.m_v.append(_num(m.get("m_v", [0.0] * 6)[axis]))
            intent = m.get("intention") or []
            s.intention.append(int(intent[axis]) if len(intent) > axis else -1)
        elif name == "hrc.RobotState":
            m = json.loads(data)
            pose = [_num(v) for v in m["pose"]]
            if axis >= ROTATIONAL:  # A B C (about z, y, x): the base-frame rotation since the first pose
                first = first or pose[ROTATIONAL:]
                value = increment_between(first, pose[ROTATIONAL:])[axis - ROTATIONAL]
            else:
                value = pose[axis]
            s.pose_t.append(t)
            s.pose.append(value)
    return s


def read_recording(path: Path, axis: int) -> Series:
    """The plotted series of one recording file."""
    from recording import iter_messages

    wanted = {"hrc.Wrench", "hrc.MotionCommand", "hrc.RobotState"}

    def records() -> Iterable[tuple[str, bytes, int]]:
        for _channel, schema, message in iter_messages(path):
            if schema is not None and schema.name in wanted:
                yield schema.name, message.data, message.publish_time or message.log_time

    return extract(records(), axis)


def phases(t: np.ndarray, intention: np.ndarray) -> list[tuple[float, float, int]]:
    """Runs of one intention as (start, end, intention), each run ending where the next begins."""
    if len(t) == 0:
        return []
    out = []
    start = 0
    for i in range(1, len(t) + 1):
        if i == len(t) or intention[i] != intention[start]:
            end = t[i] if i < len(t) else t[-1]
            out.append((float(t[start]), float(end), int(intention[start])))
            start = i
    return out


def draw(series: Series, axis: int, out: Path, title: str) -> None:
    """Write the five-panel figure to ``out`` (PNG, matplotlib's Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    starts = [v[0] for v in (series.force_t, series.cmd_t, series.pose_t) if v]
    t0 = min(starts)

    def secs(ts: list[int]) -> np.ndarray:
        return (np.asarray(ts, dtype=np.int64) - t0) / NS_PER_S

    rot = axis >= ROTATIONAL
    name = AXES[axis]
    units = {
        "force": "N m" if rot else "N", "velocity": "rad/s" if rot else "m/s",
        "disp": "rad" if rot else "m", "b": "N m s/rad" if rot else "N s/m",
        "m": "kg m$^2$" if rot else "kg",
    }
    fig, axs = plt.subplots(5, 1, sharex=True, figsize=(10, 11), constrained_layout=True)
    tc = secs(series.cmd_t)
    panels = [
        (f"{'torque' if rot else 'force'} {name} [{units['force']}]", secs(series.force_t), series.force),
        (f"velocity {name} [{units['velocity']}]", tc, series.velocity),
        (f"displacement {name} [{units['disp']}]", tc, np.cumsum(series.delta) if series.delta else []),
        (f"b_v {name} [{units['b']}]", tc, series.b_v),
        (f"m_v {name} [{units['m']}]", tc, series.m_v),
    ]
    for ax, (label, t, y) in zip(axs, panels, strict=True):
        if len(y):
            ax.plot(t, y, lw=1.2, color="C0", label="commanded" if "displacement" in label else None)
        else:
            ax.text(0.5, 0.5, "not in this recording", transform=ax.transAxes, ha="center", color="grey")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    if series.pose:
        pose = np.asarray(series.pose) - series.pose[0]
        axs[2].plot(secs(series.pose_t), pose, lw=1.0, color="C3", ls="--", label="robot pose")
        axs[2].legend(loc="upper left", fontsize=8)
    seen: set[int] = set()
    for a, b, phase in phases(tc, np.asarray(series.intention)):
        if phase in PHASE_COLOURS:
            seen.add(phase)
            for ax in axs:
                ax.axvspan(a, b, color=PHASE_COLOURS[Intention(phase)], alpha=0.5, lw=0, zorder=0)
    if seen:
        handles = [Patch(color=PHASE_COLOURS[Intention(p)], label=Intention(p).name.lower())
                   for p in sorted(seen)]
        axs[0].legend(handles=handles, loc="upper right", fontsize=8, ncol=len(handles))
    axs[-1].set_xlabel("time [s]")
    axs[0].set_title(title)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """The ``hrc plot`` command: read FILE, write the PNG, print where it is."""
    path = Path(args.file)
    axis = AXES.index(args.axis)
    out = Path(args.out) if args.out else path.with_suffix(".png")
    try:
        series = read_recording(path, axis)
    except (OSError, ValueError) as exc:
        print(f"hrc plot: {path}: {exc}", file=sys.stderr)
        return 2
    if not (series.force or series.cmd_t or series.pose):
        print(f"hrc plot: {path}: no Wrench, MotionCommand or RobotState messages to plot", file=sys.stderr)
        return 1
    out.parent.mkdir(parents=True, exist_ok=True)
    draw(series, axis, out, f"{path.name}: axis {args.axis} "
         f"({len(series.force)} wrenches, {len(series.cmd_t)} commands)")
    print(f"wrote {out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``plot`` to the ``hrc`` command."""
    p = subparsers.add_parser("plot", help="plot a recording like the paper's Fig. 8",
                              description=__doc__.splitlines()[0])
    p.add_argument("file", metavar="FILE", help="MCAP recording (whole, salvaged or cut short)")
    p.add_argument("--out", metavar="PNG", help="output image (default: FILE with .png)")
    p.add_argument("--axis", choices=AXES, default="x", help="which axis to plot (default x)")
    p.set_defaults(func=run)
