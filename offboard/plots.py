"""The paper's Figures 1-6, drawn headless: ``offboard plot LOG_DIR``.

Input is a table with the columns of ``offboard.replicate.TRAJECTORY_COLUMNS`` (``trajectory.csv`` of a
replication, or the ``trajectory.csv`` a flight writes into its log directory).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

FIGURES = (
    ("fig1_trajectories.png", "Desired vs. actual trajectories", "Position (m)"),
    ("fig2_errors.png", "Trajectory tracking errors (actual − desired)", "Error (m)"),
    ("fig3_thrust.png", "Input thrust u", "Thrust (N)"),
    ("fig4_tau1.png", "Torque τ1 (on ψ)", "Torque (N·m)"),
    ("fig5_tau2.png", "Torque τ2 (on θ)", "Torque (N·m)"),
    ("fig6_tau3.png", "Torque τ3 (on φ)", "Torque (N·m)"),
)


def paper_figures(table: np.ndarray, out_dir: Path, title_suffix: str = "") -> list[Path]:
    """Draw Figures 1-6 from a (N, 17) trajectory table into ``out_dir``; returns the PNG paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = table[:, 0]
    pos, des = table[:, 1:4], table[:, 10:13]
    u, tau = table[:, 13], table[:, 14:17]
    paths = []
    for k, (name, title, ylabel) in enumerate(FIGURES):
        fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
        if k == 0:
            for i, a in enumerate("xyz"):
                ax.plot(t, des[:, i], "--", lw=2, label=f"{a}_d")
                ax.plot(t, pos[:, i], lw=1.5, label=a)
        elif k == 1:
            for i, a in enumerate("xyz"):
                ax.plot(t, pos[:, i] - des[:, i], lw=1.5, label=f"{a} error")
        elif k == 2:
            ax.plot(t, u, lw=1.5)
        else:
            ax.plot(t, tau[:, k - 3], lw=1.0)
        ax.set_title(title + title_suffix)
        ax.set_xlabel("Time (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, ls="-.", alpha=0.6)
        if k < 2:
            ax.legend(ncol=3 if k == 0 else 1, fontsize=8)
        fig.tight_layout()
        path = out_dir / name
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def read_table(path: Path) -> np.ndarray:
    """Read a ``trajectory.csv`` (header of ``TRAJECTORY_COLUMNS``) into (N, 17)."""
    from offboard.replicate import TRAJECTORY_COLUMNS

    with open(path) as fh:
        header = fh.readline().strip().split(",")
    missing = [c for c in TRAJECTORY_COLUMNS if c not in header]
    if missing:
        raise ValueError(f"{path}: missing columns {', '.join(missing)}")
    data = np.genfromtxt(path, delimiter=",", skip_header=1, ndmin=2)
    cols = [header.index(c) for c in TRAJECTORY_COLUMNS]
    return data[:, cols]


def _handle(args: argparse.Namespace) -> int:
    log_dir = Path(args.log_dir)
    csv_path = log_dir / "trajectory.csv" if log_dir.is_dir() else log_dir
    if not csv_path.exists():
        raise FileNotFoundError(f"no trajectory.csv in {log_dir}")
    table = read_table(csv_path)
    out = Path(args.out) if args.out else csv_path.parent
    out.mkdir(parents=True, exist_ok=True)
    for p in paper_figures(table, out):
        print(p)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="draw the paper's Figures 1-6 from a replication or a flight log directory")
    p.add_argument("log_dir", help="directory holding trajectory.csv (or the CSV itself)")
    p.add_argument("--out", help="where to write the PNGs (default: beside the CSV)")
    p.set_defaults(handler=_handle)
