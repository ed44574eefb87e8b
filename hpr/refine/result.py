"""The refinement result: refined poses, forces, contact, energies; saved and reloaded.

On disk a result is a folder with two files, each written atomically:

- ``result.npz``: every array (prefixes ``refined/`` and ``initial/`` hold the two
  sequences' arrays; the object mesh is stored once) plus a JSON ``header``;
- ``summary.json``: what a person or a CSV writer wants without numpy: config,
  seed, timings, per-epoch energy terms, final energies, shapes, metrics.

A result is the :class:`hpr.learned.LearnedPhysics` the validator compares against
(``result.sequence``, ``result.hand_force``, ``result.contact_prob``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hpr.data.sequence import GROUND_TRUTH_FIELDS, Sequence
from hpr.errors import HprError
from hpr.io import read_npz_with_header, write_json_atomic, write_npz_with_header
from hpr.objects.mesh import ObjectMesh

RESULT_FORMAT = "hpr-refinement/1"
RESULT_NPZ = "result.npz"
SUMMARY_JSON = "summary.json"

_SEQUENCE_ARRAYS = (
    "object_rotvec",
    "object_transl",
    "hand_global_orient",
    "hand_transl",
    "hand_pose",
    "betas",
    "gravity",
)
_SEQUENCE_OPTIONAL = GROUND_TRUTH_FIELDS
_SEQUENCE_HEADER = ("name", "side", "hand_model", "ncomps", "flat_hand_mean", "pose_space", "fps", "meta")
_RESULT_ARRAYS = (
    "hand_vertices", "hand_joints", "normal_force", "friction_force", "contact_prob",
    "contact_distance", "net_force", "hand_force", "fd_force", "z_per_epoch",
)  # fmt: skip


@dataclass
class RefinementResult:
    """What :func:`hpr.refine.refine` returns. T frames, N object vertices, V hand vertices.

    Attributes
    ----------
    sequence : Sequence
        The refined sequence (same object, frame rate and ground truth as the input).
    initial : Sequence
        The input sequence as given to the refiner.
    hand_vertices : (T, V, 3) float32
        Refined hand mesh per frame, world frame, metres.
    hand_joints : (T, 21, 3) float
        Refined joints, OpenPose order, world frame, metres.
    normal_force, friction_force : (T, N, 3) float32
        Per object vertex, world frame, newtons, at the final z (zero where the fast
        path proved the contact probability below ``fast.p_tol``).
    contact_prob : (T, N) float32
        Contact probability p_c of every object vertex at the final z.
    contact_distance : (T, N) float32
        Signed distance of every object vertex to the refined hand, metres (positive
        outside); p_c is a function of it.
    contact_z : float
        The z (metres) of ``contact_prob``: the schedule's final value.
    net_force : (T, 3) float
        Learned net force on the object, m g + aggregated contact forces, newtons.
    hand_force : (T, 3) float
        ``net_force - m g``: the learned force of the hand on the object (what the
        validator compares with MuJoCo), newtons.
    fd_force : (T, 3) float
        ``m a`` from finite differences of the refined trajectory in SI units
        (newtons; zero at the first and last frame).
    energy_history : dict of str -> (E,) float
        Each weighted energy term summed over the batches of each epoch, plus
        ``"total"``.
    z_per_epoch : (E,) float
        Contact width used at each epoch, metres.
    config : dict
        The :class:`~hpr.refine.config.RefineConfig` as a nested dict.
    seed : int
    timings : dict of str -> float or list
        ``setup_s``, ``optimise_s``, ``finalise_s``, ``total_s``, ``epoch_s`` (list).
    epochs_completed : int
    interrupted : bool
        True if the run was stopped (Ctrl-C) before the last epoch; the result is the
        state after the last complete epoch.
    metrics : dict
        Filled by callers (e.g. :mod:`hpr.evaluate`); saved in the summary.
    """

    sequence: Sequence
    initial: Sequence
    hand_vertices: np.ndarray
    hand_joints: np.ndarray
    normal_force: np.ndarray
    friction_force: np.ndarray
    contact_prob: np.ndarray
    contact_distance: np.ndarray
    contact_z: float
    net_force: np.ndarray
    hand_force: np.ndarray
    fd_force: np.ndarray
    energy_history: dict[str, np.ndarray]
    z_per_epoch: np.ndarray
    config: dict[str, Any]
    seed: int
    timings: dict[str, Any] = field(default_factory=dict)
    epochs_completed: int = 0
    interrupted: bool = False
    metrics: dict[str, Any] = field(default_factory=dict)

    @property
    def contact_map(self) -> np.ndarray:
        """(N,) float64, the predicted contact map: p_c averaged over frames.

        Recomputed in float64 from ``contact_distance``, so vertices far from the hand
        keep distinct (tiny) values and a ranking metric (AUC) sees their order.
        """
        p0 = float(self.config.get("physics", {}).get("p0", 0.5))
        return contact_map_from_distance(self.contact_distance, self.contact_z, p0)

    @property
    def needed_hand_force(self) -> np.ndarray:
        """(T, 3) float64, ``m a - m g``: the hand force the refined motion needs, newtons.

        What the learned ``hand_force`` should equal if Newton's law holds exactly;
        NaN at the first and last frame, where the acceleration is not defined.
        """
        gravity_force = np.asarray(self.net_force, dtype=np.float64) - np.asarray(self.hand_force, dtype=np.float64)
        needed = np.asarray(self.fd_force, dtype=np.float64) - gravity_force
        needed[[0, -1]] = np.nan
        return needed

    def final_energies(self) -> dict[str, float]:
        """Last epoch's value of each energy term."""
        return {k: float(v[-1]) for k, v in self.energy_history.items() if len(v)}

    def summary(self) -> dict[str, Any]:
        """The JSON summary (no arrays except short per-epoch lists)."""
        return {
            "format": RESULT_FORMAT,
            "sequence": self.sequence.name,
            "object": self.sequence.object.name,
            "num_frames": self.sequence.num_frames,
            "num_object_vertices": int(self.contact_prob.shape[1]),
            "seed": self.seed,
            "epochs_completed": self.epochs_completed,
            "interrupted": self.interrupted,
            "config": self.config,
            "timings": self.timings,
            "final_energies": self.final_energies(),
            "energy_history": {k: np.asarray(v).tolist() for k, v in self.energy_history.items()},
            "z_per_epoch": np.asarray(self.z_per_epoch).tolist(),
            "contact_z": self.contact_z,
            "metrics": self.metrics,
        }

    # --------------------------------------------------------------------- io
    def save(self, directory: str | Path) -> Path:
        """Write ``result.npz`` and ``summary.json`` into ``directory`` (created)."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        obj = self.sequence.object
        arrays: dict[str, np.ndarray] = {
            "object/vertices": obj.vertices,
            "object/faces": obj.faces,
            "object/center_of_mass": np.asarray(obj.center_of_mass),
            "object/inertia": np.asarray(obj.inertia),
        }
        for prefix, seq in (("refined", self.sequence), ("initial", self.initial)):
            for key in _SEQUENCE_ARRAYS + _SEQUENCE_OPTIONAL:
                value = getattr(seq, key)
                if value is not None:
                    arrays[f"{prefix}/{key}"] = np.asarray(value)
        for key in _RESULT_ARRAYS:
            arrays[key] = np.asarray(getattr(self, key))
        for key, value in self.energy_history.items():
            arrays[f"energy/{key}"] = np.asarray(value, dtype=np.float64)
        header = {
            "format": RESULT_FORMAT,
            "object": {"name": obj.name, "mass": obj.mass, "source": obj.source},
            "refined": {k: getattr(self.sequence, k) for k in _SEQUENCE_HEADER},
            "initial": {k: getattr(self.initial, k) for k in _SEQUENCE_HEADER},
            "config": self.config,
            "seed": self.seed,
            "timings": self.timings,
            "epochs_completed": self.epochs_completed,
            "interrupted": self.interrupted,
            "metrics": self.metrics,
            "contact_z": self.contact_z,
        }
        write_npz_with_header(directory / RESULT_NPZ, header, arrays)
        write_json_atomic(directory / SUMMARY_JSON, self.summary())
        return directory

    @classmethod
    def load(cls, directory: str | Path) -> RefinementResult:
        """Read a result written by :meth:`save` (``directory`` or its ``result.npz``)."""
        directory = Path(directory)
        path = directory if directory.suffix == ".npz" else directory / RESULT_NPZ
        header, arrays = read_npz_with_header(
            path, "refinement result", RESULT_FORMAT, required=_RESULT_ARRAYS + ("object/vertices", "object/faces")
        )
        meta = header["object"]
        obj = ObjectMesh(
            name=meta["name"],
            vertices=arrays["object/vertices"],
            faces=arrays["object/faces"],
            mass=float(meta["mass"]),
            center_of_mass=arrays["object/center_of_mass"],
            inertia=arrays["object/inertia"],
            source=meta.get("source", ""),
        )
        sequences = {}
        for prefix in ("refined", "initial"):
            kwargs = {
                k: arrays[f"{prefix}/{k}"] for k in _SEQUENCE_ARRAYS + _SEQUENCE_OPTIONAL if f"{prefix}/{k}" in arrays
            }
            try:
                sequences[prefix] = Sequence(object=obj, **header[prefix], **kwargs)
            except (TypeError, KeyError) as exc:
                raise HprError(f"refinement result {path}: the {prefix} sequence is incomplete ({exc})") from None
        energy = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("energy/")}
        return cls(
            sequence=sequences["refined"],
            initial=sequences["initial"],
            energy_history=energy,
            config=header.get("config", {}),
            seed=int(header.get("seed", 0)),
            timings=header.get("timings", {}),
            epochs_completed=int(header.get("epochs_completed", 0)),
            interrupted=bool(header.get("interrupted", False)),
            metrics=header.get("metrics", {}),
            contact_z=float(header.get("contact_z", 0.002)),
            **{k: arrays[k] for k in _RESULT_ARRAYS},
        )


def contact_map_from_distance(distance: np.ndarray, z: float, p0: float) -> np.ndarray:
    """(T, N) signed distances -> (N,) float64 mean contact probability over frames.

    ``p_c = sigmoid(-(6 / z) d + logit(p0))``, evaluated stably in float64.
    """
    from scipy.special import expit

    logit = -np.log(1.0 / p0 - 1.0)
    return expit(np.asarray(distance, dtype=np.float64) * (-6.0 / z) + logit).mean(axis=0)
