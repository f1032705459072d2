"""The samples of one run (:class:`Trajectory`, time on axis 0) and the error of a run that could
not finish (:class:`SimulationError`, which keeps the samples up to the failure)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SAVE_CHUNK = 8 << 20  # [bytes] written between two progress reports


class SimulationError(RuntimeError):
    """A run that could not finish; ``partial`` holds the trajectory up to the failure."""

    def __init__(self, message: str, partial: Trajectory | None = None):
        super().__init__(message)
        self.partial = partial


@dataclass
class Trajectory:
    """Samples of one run; time is axis 0. Units: s, m, m/s, N, rad."""

    t: np.ndarray  # (T,)
    pos: np.ndarray  # (T, N, 2)
    vel: np.ndarray  # (T, N, 2)
    v_ref: np.ndarray  # (T, N, 2) reference velocity
    u: np.ndarray  # (T, N, 2) applied drive force (after saturation and speed limit)
    collisions: list[tuple[float, str, str]] = field(default_factory=list)  # onset time, geoms
    heading: np.ndarray | None = None  # (T, N) [rad] a wheeled plant's chassis yaw, else None

    def __len__(self) -> int:
        return len(self.t)

    def head(self, n: int) -> Trajectory:
        """The first ``n`` samples (used for partial results of a failed run)."""
        heading = None if self.heading is None else self.heading[:n]
        return Trajectory(self.t[:n], self.pos[:n], self.vel[:n], self.v_ref[:n], self.u[:n],
                          self.collisions, heading)  # fmt: skip

    def save(self, path, progress=None, **extra: float) -> None:
        """Write the arrays (and any ``extra`` scalars) to an ``.npz`` (a path or a
        binary file open for writing), as :func:`numpy.savez` does (``heading`` only when
        present: a point mass's file is as before), in chunks of ``SAVE_CHUNK``
        bytes, telling ``progress(fraction)`` (if given) after each. Stored, not deflated:
        recorded floats deflate by only ~7 %, at ~14 s per 100 MB here."""
        import zipfile

        arrays = dict(
            t=self.t, pos=self.pos, vel=self.vel, v_ref=self.v_ref, u=self.u,
            collision_times=np.array([c[0] for c in self.collisions], dtype=float),
            collision_geoms=np.array([c[1:] for c in self.collisions], dtype=str).reshape(-1, 2),
            **({} if self.heading is None else {"heading": self.heading}),
            **{k: np.asarray(v) for k, v in extra.items()},
        )  # fmt: skip
        total = max(1, sum(a.nbytes for a in arrays.values()))
        done = 0
        with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as zf:
            for name, a in arrays.items():
                a = np.require(a, requirements="C")  # keeps a 0-d scalar 0-d
                with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                    np.lib.format.write_array_header_1_0(
                        fh, np.lib.format.header_data_from_array_1_0(a)
                    )
                    flat = a.reshape(-1).view(np.uint8) if a.dtype.kind != "U" else None
                    if flat is None:
                        fh.write(a.tobytes())
                        continue
                    for lo in range(0, len(flat), SAVE_CHUNK):
                        fh.write(flat[lo : lo + SAVE_CHUNK].data)
                        done += min(SAVE_CHUNK, len(flat) - lo)
                        if progress is not None:
                            progress(done / total)  # fmt: skip

    @classmethod
    def load(cls, path: str) -> tuple[Trajectory, dict[str, float]]:
        """Read a file written by :meth:`save`: the trajectory and its ``extra`` scalars."""
        with open(path, "rb") as f, np.load(f) as z:  # a damaged file leaks no handle
            traj = cls(z["t"], z["pos"], z["vel"], z["v_ref"], z["u"])
            traj.collisions = [
                (float(t), str(g1), str(g2))
                for t, (g1, g2) in zip(z["collision_times"], z["collision_geoms"], strict=True)
            ]
            if "heading" in z.files:
                traj.heading = z["heading"]
            names = set(z.files) - {"t", "pos", "vel", "v_ref", "u", "collision_times",
                                    "collision_geoms", "heading"}  # fmt: skip
            extra = {name: float(z[name]) for name in names}
        return traj, extra
