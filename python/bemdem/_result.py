"""What a run returns, as numpy arrays."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Dict, List, NamedTuple, Optional

import numpy as np


class ProbeError(NamedTuple):
    """Error of one probe column against the analytic solution, as fractions of ``scale``
    (the static displacement, m)."""

    rms: float
    max: float
    scale: float


@dataclass(frozen=True)
class Frames:
    """The particle snapshots of a run, stacked: F frames of P particles."""

    step: np.ndarray
    """(F,) step number of each frame."""
    time: np.ndarray
    """(F,) time of each frame, s."""
    position: np.ndarray
    """(F, P, 2) particle centres, m."""
    displacement: np.ndarray
    """(F, P, 2) displacements from the start, m."""
    velocity: np.ndarray
    """(F, P, 2) velocities at the half step, m/s."""
    force: np.ndarray
    """(F, P, 2) resultant force on each particle (contacts and loads), N."""
    rotation: np.ndarray
    """(F, P) rotation from the start, rad."""
    angular_velocity: np.ndarray
    """(F, P) angular velocity at the half step, rad/s."""
    stress: np.ndarray
    """(F, P, 4) Love-Weber stress (σxx, σxy, σyx, σyy), Pa, tension positive."""
    damage: np.ndarray
    """(F, P) fraction of each particle's initial bonds that are broken."""
    radius: np.ndarray
    """(P,) particle radii, m."""

    def __len__(self) -> int:
        return len(self.time)


@dataclass(frozen=True)
class Result:
    """The result of a run: probe histories, the analytic solution where the case has one, the
    errors against it, the frames and the summary (what summary.json holds)."""

    t: np.ndarray
    """(N+1,) times t_n, s."""
    columns: List[str]
    """Probe column names in the order of probes.csv, e.g. ["A.ur", "C.ux", "C.uy"]."""
    probes: Dict[str, np.ndarray]
    """Each probe column's history, m (bitwise the values probes.csv prints)."""
    velocity: Dict[str, np.ndarray]
    """Each probe column's velocity, m/s, keyed by the displacement column (probe_velocity.csv
    names it C.vx for C.ux): the second-order derivative of the series, the one PPV is taken from."""
    analytic: Optional[Dict[str, np.ndarray]]
    """The analytic solution at the same times, where the case has one."""
    errors: Dict[str, ProbeError]
    """Errors against the analytic solution, per column."""
    frames: Frames
    summary: dict
    """summary.json: case, version, fingerprint, run (figures), errors_vs_analytic, resolved_case."""
    broken_bonds: Dict[str, np.ndarray] = field(default_factory=dict)
    """Every bond broken over the run, in the order they broke: time, step, i, j, mode (1 tension,
    2 shear), x, y (contact point), normal_force, shear_force (the trial forces that broke it)."""
    energy: Dict[str, np.ndarray] = field(default_factory=dict)
    """(F,) the energy account at each frame, J: kinetic, rotational, elastic, friction,
    broken_bonds, work_of_loads, into_bem, residual (as energy.csv)."""
    probe_stress: Dict[str, np.ndarray] = field(default_factory=dict)
    """(F, 4) mean Love-Weber stress of each particle probe's particles, per frame."""
    notices: List[str] = field(default_factory=list)
    """What the run had to tell (e.g. a refactorised K)."""

    def probe_matrix(self) -> np.ndarray:
        """(N+1, columns) probe values in column order (probes.csv without t)."""
        return np.column_stack([self.probes[c] for c in self.columns]) if self.columns else np.empty((len(self.t), 0))

    @classmethod
    def _from_native(cls, raw: dict) -> "Result":
        summary = json.loads(raw["summary_json"])
        errors = raw.get("errors")
        if errors is None:
            errors = {e["column"]: e for e in summary.get("errors_vs_analytic", [])}
        f = raw["frames"]
        frames = Frames(
            step=np.asarray(f["step"], dtype=np.int64),
            time=f["time"],
            position=f["position"],
            displacement=f["displacement"],
            velocity=f["velocity"],
            force=f["force"],
            rotation=f["rotation"],
            angular_velocity=f["angular_velocity"],
            stress=f["stress"],
            damage=f["damage"],
            radius=f["radius"],
        )
        return cls(
            t=raw["t"],
            columns=list(raw["columns"]),
            probes=dict(raw["probes"]),
            velocity=dict(raw["velocity"]),
            analytic=None if raw["analytic"] is None else dict(raw["analytic"]),
            errors={k: ProbeError(float(v["rms"]), float(v["max"]), float(v["scale"])) for k, v in errors.items()},
            frames=frames,
            summary=summary,
            broken_bonds={k: np.asarray(v) for k, v in raw["broken_bonds"].items()},
            energy=dict(raw["energy"]),
            probe_stress=dict(raw["probe_stress"]),
            notices=list(raw["notices"]),
        )

    def __repr__(self) -> str:
        errs = ", ".join(f"{k}: RMS {100 * e.rms:.3f} %" for k, e in self.errors.items())
        return f"Result({len(self.t)} times, columns {self.columns}, {len(self.frames)} frames{'; ' + errs if errs else ''})"
