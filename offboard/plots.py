"""The paper's Figures 1-6, drawn headless: ``offboard plot LOG_DIR``.

Input is a table with the columns of ``offboard.trajectory_table.TRAJECTORY_COLUMNS`` (``trajectory.csv`` of a
replication, or the ``trajectory.csv`` a flight writes into its log directory), in the paper's frame: x north,
y east, z up (m). The tracking error is the paper's e1 = ζ_d − ζ (eq. 6): desired minus actual, the sign of the
``e_*_m`` columns of a flight's ``controller.csv``.

What Figures 3-6 show depends on what was flown. In a replication and in a flight with torque setpoints the law's
thrust u and torques τ drove the plant: they are drawn as the paper draws them. A flight with attitude setpoints
sent an attitude and a normalized thrust, and the vehicle's own attitude loop made the torques: Figure 3 is the
thrust sent in the vehicle's own terms (0..1) and Figures 4-6 the attitude sent against the vehicle's, per angle
(``ATTITUDE_FIGURES``, from the ``sp_*`` columns of the flight's ``controller.csv``: :func:`read_sent`). Without
that file the law's τ are drawn, labelled as computed and not sent.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from offboard.frames import paper_angles_from_quat
from offboard.trajectory_table import TRAJECTORY_COLUMNS

AXES = ("North", "East", "Up")
ERROR_TEXT = "e1 = desired − actual"
NOT_SENT = "computed by the law, not sent (attitude setpoints)"
FIGURES = (
    ("fig1_trajectories.png", "Desired vs. actual trajectory", "Position (m)"),
    ("fig2_errors.png", f"Tracking error {ERROR_TEXT}", "Error (m)"),
    ("fig3_thrust.png", "Input thrust u", "Thrust (N)"),
    ("fig4_tau1.png", "Torque τ1 (on ψ)", "Torque (N·m)"),
    ("fig5_tau2.png", "Torque τ2 (on θ)", "Torque (N·m)"),
    ("fig6_tau3.png", "Torque τ3 (on φ)", "Torque (N·m)"),
)
# A flight with attitude setpoints: what was sent, in place of Figures 3-6 of the law's u and τ.
ATTITUDE_FIGURES = (
    ("fig3_thrust.png", "Thrust sent, normalized (the vehicle's own terms)", "Thrust (0..1)"),
    ("fig4_psi.png", "Heading ψ: attitude setpoint sent vs. vehicle", "ψ (deg)"),
    ("fig5_theta.png", "θ (pitch): attitude setpoint sent vs. vehicle", "θ (deg)"),
    ("fig6_phi.png", "φ (roll): attitude setpoint sent vs. vehicle", "φ (deg)"),
)
PLAN_VIEW = "plan_north_east.png"  # the flight from above, beside the paper's six figures
OUTPUTS = ("attitude", "torque")
SENT_PHASES = ("trajectory", "hold")  # the rows of controller.csv that trajectory.csv has (its t = 0 at the first)


class SentSetpoints:
    """The attitude setpoints a flight sent over the trajectory and the hold (``controller.csv``), on
    ``trajectory.csv``'s time axis.

    Attributes
    ----------
    t_s : ndarray (N,)
        Seconds from the trajectory's start.
    thrust : ndarray (N,)
        The normalized thrust sent (0..1).
    eta_setpoint_rad, eta_rad : ndarray (N, 3)
        (ψ, θ, φ) of the attitude sent (its q_ned_frd in the paper's angles) and of the vehicle (the state the
        service read), rad.
    """

    def __init__(self, t_s: np.ndarray, thrust: np.ndarray, eta_setpoint_rad: np.ndarray, eta_rad: np.ndarray):
        self.t_s, self.thrust = t_s, thrust
        self.eta_setpoint_rad, self.eta_rad = eta_setpoint_rad, eta_rad


def paper_figures(table: np.ndarray, out_dir: Path, title_suffix: str = "", output: str | None = None,
                  sent: SentSetpoints | None = None) -> list[Path]:
    """Draw Figures 1-6 and the plan view (:func:`plan_view`) from a (N, 17) trajectory table into ``out_dir``;
    returns the PNG paths.

    Parameters
    ----------
    table : ndarray (N, 17)
        Rows in ``TRAJECTORY_COLUMNS`` order.
    out_dir : Path
        Where the PNGs go.
    title_suffix : str
        Appended to every title (e.g. " (flight over MAVLink)").
    output : {"attitude", "torque"} or None
        The setpoints a flight sent; None for a replication. With ``"attitude"`` and ``sent``, Figures 3-6 are
        ``ATTITUDE_FIGURES``; with ``"attitude"`` alone the torque figures are labelled as computed by the law and
        not sent.
    sent : SentSetpoints, optional
        What an attitude flight sent (:func:`read_sent`).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = table[:, 0]
    pos, des = table[:, 1:4], table[:, 10:13]
    u, tau = table[:, 13], table[:, 14:17]
    torque_sent = output != "attitude"
    paths = []
    figures = FIGURES if torque_sent or sent is None else FIGURES[:2]
    for k, (name, title, ylabel) in enumerate(figures):
        if k == 0:
            fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), dpi=110, sharex=True)
            for i, ax in enumerate(axes):
                # actual wide and pale underneath, desired dashed on top: both stay visible where they coincide
                (actual,) = ax.plot(t, pos[:, i], color=f"C{i}", lw=3.0, alpha=0.6, label="actual")
                (desired,) = ax.plot(t, des[:, i], "k--", lw=1.2, label="desired")
                ax.set_ylabel(f"{AXES[i]} (m)")
                ax.grid(True, ls="-.", alpha=0.6)
                ax.legend(handles=[desired, actual], loc="best", fontsize=8)
            axes[0].set_title(title + title_suffix)
            axes[-1].set_xlabel("Time (s)")
        else:
            fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
            if k == 1:
                for i, a in enumerate(AXES):
                    ax.plot(t, des[:, i] - pos[:, i], color=f"C{i}", lw=1.5, label=f"{a}")
                ax.legend(fontsize=8, title=ERROR_TEXT, title_fontsize=8)
            elif k == 2:
                ax.plot(t, u, lw=1.5)
            elif torque_sent:
                ax.plot(t, tau[:, k - 3], lw=1.0)
            else:
                ax.plot(t, tau[:, k - 3], color="0.5", ls="--", lw=1.0, label=NOT_SENT)
                ax.legend(fontsize=8, loc="best")
                title = f"{title}: {NOT_SENT.split(' (')[0]}"
            ax.set_title(title + title_suffix, fontsize=11 if torque_sent or k < 3 else 9.5)
            _time_axes(ax, ylabel)
        paths.append(_save(fig, out_dir / name))
    if not torque_sent and sent is not None:
        paths.extend(_attitude_figures(sent, out_dir, title_suffix))
    paths.append(plan_view(t, pos, des, out_dir, title_suffix))
    return paths


def _attitude_figures(sent: SentSetpoints, out_dir: Path, title_suffix: str) -> list[Path]:
    """``ATTITUDE_FIGURES``: the thrust sent, and each angle's setpoint sent against the vehicle's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for k, (name, title, ylabel) in enumerate(ATTITUDE_FIGURES):
        fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
        if k == 0:
            ax.plot(sent.t_s, sent.thrust, lw=1.2, label="sent")
            ax.legend(fontsize=8, loc="best")
        else:
            i = k - 1
            ax.plot(sent.t_s, np.degrees(sent.eta_rad[:, i]), color=f"C{i}", lw=3.0, alpha=0.6, label="vehicle")
            ax.plot(sent.t_s, np.degrees(sent.eta_setpoint_rad[:, i]), "k--", lw=1.0, label="setpoint sent")
            ax.legend(fontsize=8, loc="best")
        ax.set_title(title + title_suffix, fontsize=11)
        _time_axes(ax, ylabel)
        paths.append(_save(fig, out_dir / name))
    return paths


def _time_axes(ax: Any, ylabel: str) -> None:
    """A figure's axes against time: labels and the grid every figure has."""
    ax.set_xlabel("Time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, ls="-.", alpha=0.6)


def _save(fig: Any, path: Path) -> Path:
    """Lay out, write and close ``fig``; returns ``path``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def read_sent(controller_csv: Path) -> SentSetpoints | None:
    """The attitude setpoints of a flight's ``controller.csv`` over the trajectory and the hold, on
    ``trajectory.csv``'s time axis; None when the file is missing or unreadable, or sent no attitude there."""
    try:
        with open(controller_csv, newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.DictReader(fh) if r.get("phase") in SENT_PHASES]
        data = np.array([[float(r[c]) for c in ("t_s", "sp_qw", "sp_qx", "sp_qy", "sp_qz", "sp_thrust", "psi_rad",
                                                 "theta_rad", "phi_rad")] for r in rows], dtype=float)
    except (OSError, ValueError, KeyError, TypeError, csv.Error):
        return None
    if data.ndim != 2 or len(data) == 0:
        return None
    data = data[np.all(np.isfinite(data[:, 1:6]), axis=1)]
    if len(data) == 0:
        return None
    eta_sp = np.array([paper_angles_from_quat(q) for q in data[:, 1:5]])
    return SentSetpoints(data[:, 0] - data[0, 0], data[:, 5], eta_sp, data[:, 6:9])


def plan_view(t: np.ndarray, position_m: np.ndarray, desired_m: np.ndarray, out_dir: Path,
              title_suffix: str = "") -> Path:
    """The flight seen from above: North against East (paper frame x, y; m), desired dashed over actual, equal
    axes, the start and the end marked. Written as ``PLAN_VIEW`` in ``out_dir``; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 6.0), dpi=110)
    ax.plot(position_m[:, 1], position_m[:, 0], color="C0", lw=3.0, alpha=0.6, label="actual")
    ax.plot(desired_m[:, 1], desired_m[:, 0], "k--", lw=1.2, label="desired")
    ax.plot(position_m[0, 1], position_m[0, 0], "o", color="C2", label=f"start (t = {t[0]:.1f} s)")
    ax.plot(position_m[-1, 1], position_m[-1, 0], "s", color="C3", label=f"end (t = {t[-1]:.1f} s)")
    ax.set_xlabel("East (m)")
    ax.set_ylabel("North (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, ls="-.", alpha=0.6)
    ax.legend(fontsize=8, loc="best")
    ax.set_title("Plan view, North against East" + title_suffix, fontsize=11)
    return _save(fig, out_dir / PLAN_VIEW)


class TrajectoryTableError(ValueError):
    """A file that is not a trajectory table, or one without samples; ``str()`` is one line."""


def read_table(path: Path) -> np.ndarray:
    """Read a ``trajectory.csv`` (a header with ``TRAJECTORY_COLUMNS``) into (N, 17).

    Raises
    ------
    TrajectoryTableError
        Not a text CSV, columns missing, a value that is not a number, or no rows.
    """
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError:
        raise TrajectoryTableError(f"{path}: not a trajectory CSV (not text)") from None
    except csv.Error as exc:
        raise TrajectoryTableError(f"{path}: not a trajectory CSV ({exc})") from None
    header = [c.strip() for c in rows[0]] if rows else []
    missing = [c for c in TRAJECTORY_COLUMNS if c not in header]
    if missing:
        raise TrajectoryTableError(f"{path}: not a trajectory CSV (missing columns {', '.join(missing)})")
    cols = [header.index(c) for c in TRAJECTORY_COLUMNS]
    data = []
    for line, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            data.append([float(row[c]) for c in cols])
        except (ValueError, IndexError):
            raise TrajectoryTableError(f"{path}: line {line} is not a row of {len(header)} numbers") from None
    if not data:
        raise TrajectoryTableError(f"{path}: no samples (the header only: the flight never started its trajectory)")
    return np.array(data, dtype=float)


def output_of(csv_path: Path) -> str | None:
    """The setpoints a flight sent (``"attitude"`` / ``"torque"``), None for a replication.

    From the ``output`` key of a ``metrics.json`` beside the CSV or one directory up (``offboard run`` writes
    it into its log directory, ``offboard demo`` beside ``logs/``); else from the setpoint columns of a
    ``controller.csv`` beside it (finite ``sp_torque_x``: torque). A replication has neither.
    """
    for folder in (csv_path.parent, csv_path.parent.parent):
        try:
            value = json.loads((folder / "metrics.json").read_text(encoding="utf-8")).get("output")
        except (OSError, ValueError, AttributeError):
            continue
        if value in OUTPUTS:
            return str(value)
    log = csv_path.parent / "controller.csv"
    try:
        with open(log, newline="", encoding="utf-8") as fh:
            for row in csv.DictReader(fh):
                if row.get("phase") in ("trajectory", "hold"):
                    return "torque" if math.isfinite(float(row.get("sp_torque_x") or "nan")) else "attitude"
    except (OSError, ValueError, csv.Error):
        return None
    return None


def _handle(args: argparse.Namespace) -> int:
    from offboard.errors import UserError

    log_dir = Path(args.log_dir)
    if log_dir.is_dir():
        candidates = [log_dir / "trajectory.csv", log_dir / "logs" / "trajectory.csv"]
        csv_path = next((p for p in candidates if p.is_file()), candidates[0])
    else:
        csv_path = log_dir
    if not csv_path.is_file():
        raise UserError(f"no trajectory.csv in {log_dir}")
    try:
        table = read_table(csv_path)
    except TrajectoryTableError as exc:
        raise UserError(str(exc)) from None
    output = output_of(csv_path)
    sent = read_sent(csv_path.parent / "controller.csv") if output == "attitude" else None
    out = Path(args.out) if args.out else csv_path.parent
    out.mkdir(parents=True, exist_ok=True)
    note = "replication" if output is None else f"flight with {output} setpoints"
    print(f"offboard plot: {len(table)} samples of a {note} from {csv_path}")
    for p in paper_figures(table, out, output=output, sent=sent):
        print(p)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="draw the paper's Figures 1-6 from a replication or a flight log directory")
    p.add_argument("log_dir", help="directory holding trajectory.csv (or logs/trajectory.csv), or the CSV itself")
    p.add_argument("--out", help="where to write the PNGs (default: beside the CSV)")
    p.set_defaults(handler=_handle)
