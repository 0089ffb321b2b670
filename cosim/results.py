"""Results on disk: CSV that fmpy's tools read (``fmpy.util.read_csv``) and PNG plots."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .master import Result


def write_csv(result: Result, path: str | Path, prefix: str = "") -> Path:
    """Columns ``time`` then ``<prefix><name>`` for each recorded signal, one row per sample."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ",".join(["time"] + [f'{prefix}{n}' for n in result.names])
    data = np.column_stack([result.time, result.values])
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.17g")
    return path


def plot(result: Result, path: str | Path, signals: list[str], title: str = "") -> Path:
    """One panel per signal against time, events marked; written as PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(len(signals), 1, sharex=True, figsize=(8, 2.2 * len(signals) + 0.6), squeeze=False)
    for ax, name in zip(axes[:, 0], signals):
        ax.plot(result.time, result[name], lw=1.0)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    impacts = result.impact_times()
    if len(impacts):
        axes[0, 0].plot(impacts, np.interp(impacts, result.time, result[signals[0]]), "r.", ms=3, label="impacts")
        axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
