"""Files written for one run (``mjswarm run --out DIR``): trajectory, summary, Figs. 4/5.

Every file is written under a temporary name and renamed when complete, so a failure never
leaves a half-written file under its final name.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def write_json(obj, path: str | os.PathLike) -> str:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(json.dumps(obj, indent=1, allow_nan=False) + "\n")
    os.replace(tmp, path)
    return str(path)


def write_trajectory(traj, path: str | os.PathLike) -> str:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial.npz")
    traj.save(str(tmp))
    os.replace(tmp, path)
    return str(path)


def write_run_outputs(result, out_dir: str | os.PathLike, *, stem: str | None = None) -> list[str]:
    """``trajectory.npz``, ``summary.json`` and ``fig_run.png`` (Figs. 4/5 layout) in
    ``out_dir`` (names prefixed with ``stem_`` when given)."""
    from mjswarm.figures import plot_run

    out = Path(out_dir)
    prefix = f"{stem}_" if stem else ""
    return [
        write_trajectory(result.trajectory, out / f"{prefix}trajectory.npz"),
        write_json(result.summary(), out / f"{prefix}summary.json"),
        plot_run(result, out / f"{prefix}fig_run.png"),
    ]
