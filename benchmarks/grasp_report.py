"""What each grasp of a data set touches, and a contact sheet to look at them all.

    python benchmarks/grasp_report.py DATA --csv reports/grasps_split0.csv --sheet reports/grasps_split0.png

For every one-handed grasp of a ContactPose-layout data set (hpr's benchmark or the
real one), from the stored hand and the stored contact map:

- ``contact_share_pct``: object vertices in contact (processed map >= 0.4), % of all;
  ``unobserved_pct``: vertices the capture marks 0 (not observed);
- ``touching_segments``: the hand segments (palm, and each finger's proximal, middle
  and distal phalanx) with a skin sample (the generator's, 2 mm apart) within 1 mm of
  the object or inside it, and their count;
  ``palm_contact``: the palm is one of them; ``thumb_contact``: a thumb phalanx is;
- ``contact_on_palm_pct`` ... ``contact_on_distal_pct``: where the ground-truth contact
  lies, the share of contact vertices whose closest hand point is on the palm or on a
  proximal, middle or distal phalanx;
- ``finger_pose_from_mean_rad``: the norm of the 45-D finger pose minus MANO's
  ``hands_mean``, radians (the paper's multiplicative noise scales this offset);
- ``stored_pr_auc_pct`` / ``stored_roc_auc_pct``: the stored hand's own contact
  probability (the refiner's p_c at z = 2 mm) scored against the map: how well a
  perfect refinement to the stored hand could score;
- ``strategy`` and ``grasp_class`` from ``bench_summary.csv`` when the data set has one.

The contact sheet draws each grasp: the object's vertices, the contact ones (map >= 0.4)
coloured by value, and the hand's mesh over them, translucent, seen from the hand's side.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: MANO's 16 segments: the palm (joint 0), then three phalanges per finger in MANO's
#: joint order (index, middle, little, ring, thumb).
SEGMENT_NAMES = ["palm"] + [
    f"{finger}_{part}"
    for finger in ("index", "middle", "pinky", "ring", "thumb")
    for part in ("proximal", "middle", "distal")
]
PHALANX_KIND = ["palm"] + ["proximal", "middle", "distal"] * 5
TOUCH_DISTANCE = 0.001


def grasp_row(ref, hand, fill, samples) -> tuple[dict, dict]:
    """One grasp's statistics (a CSV row) and what the contact sheet draws of it.

    ``fill`` closes the hand mesh; ``samples`` are the hand's skin samples (the
    generator's, :class:`hpr.bench.hand_samples.HandSamples`), both made once per report.
    """
    import torch

    from hpr import metrics
    from hpr.data.contactpose import read_contact_ply
    from hpr.data.loading import load_grasp
    from hpr.geometry.distances import MeshTopology, signed_distance
    from hpr.geometry.rotations import axis_angle_to_matrix_np
    from hpr.hand.layer import pose_sequence_hand
    from hpr.refine.force_field import contact_probability

    seq = load_grasp(ref, hand_model=hand)
    obj = seq.object
    pose = seq.finger_pose_per_frame()[0]
    rot = axis_angle_to_matrix_np(seq.object_rotvec[0])
    hand_v = (pose_sequence_hand(hand, seq, [0]).vertices[0].numpy() - seq.object_transl[0]) @ rot  # object frame
    topology = fill.topology()
    with torch.no_grad():
        to_hand = signed_distance(torch.as_tensor(obj.vertices), fill.vertices(torch.as_tensor(hand_v)), topology)
        skin = samples(torch.as_tensor(hand_v)[None])[0]
        to_object = signed_distance(
            skin, torch.as_tensor(obj.vertices), MeshTopology(obj.faces, num_vertices=obj.num_vertices)
        )
    segment = hand.segment_of_vertex
    touching = sorted(set(samples.segment.numpy()[to_object.distance.numpy() <= TOUCH_DISTANCE].tolist()))
    nearest_kind = np.asarray(PHALANX_KIND)[fill.face_labels(segment)[to_hand.face.numpy()]]

    gt = np.asarray(seq.gt_contact)
    _, raw = read_contact_ply(Path(ref.path) / f"{ref.object_name}.ply", ref.name)
    # In a "raw" encoded data set (hpr's before benchmark v2) 0 means no contact, not unobserved.
    unobserved = (raw == 0) if seq.meta.get("contact_processing") == "contactpose" else np.zeros(len(raw), dtype=bool)
    contact = gt >= 0.4
    p_c = contact_probability(to_hand.distance, 0.002, 0.5).numpy()
    auc = metrics.contact_auc(p_c, gt)
    offset = np.asarray(hand.hands_components[: len(pose)]).T @ pose  # full pose minus hands_mean
    row = {
        "grasp": ref.name,
        "object": ref.object_name,
        "contact_share_pct": 100.0 * contact.mean(),
        "unobserved_pct": 100.0 * unobserved.mean(),
        "touching_segments": "+".join(SEGMENT_NAMES[s] for s in touching),
        "num_touching_segments": len(touching),
        "palm_contact": 0 in touching,
        "thumb_contact": any(s >= 13 for s in touching),
        **{
            f"contact_on_{k}_pct": 100.0 * float((nearest_kind[contact] == k).mean()) if contact.any() else 0.0
            for k in ("palm", "proximal", "middle", "distal")
        },
        "finger_pose_from_mean_rad": float(np.linalg.norm(offset)),
        "stored_pr_auc_pct": 100.0 * auc.pr_auc,
        "stored_roc_auc_pct": 100.0 * auc.roc_auc,
    }
    drawing = {
        "name": ref.name,
        "object": obj.vertices,
        "gt": gt,
        "observed": ~unobserved,
        "hand": hand_v,
        "faces": hand.f,
    }
    return row, drawing


def contact_sheet(drawings: list[dict], path: Path, columns: int = 4) -> Path:
    """The grid of grasp pictures, written atomically as a PNG."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from hpr.io import atomic_path
    from hpr.pipeline.plots import new_figure

    rows = int(np.ceil(len(drawings) / columns))
    fig = new_figure(3.2 * columns, 3.2 * rows)
    for k, d in enumerate(drawings):
        ax = fig.add_subplot(rows, columns, k + 1, projection="3d")
        obj, hand = d["object"], d["hand"]
        contact = d["gt"] >= 0.4
        rest = ~contact
        colour = np.where(
            d["observed"][rest, None], np.array([[0.55, 0.65, 0.85, 1.0]]), np.array([[0.35, 0.35, 0.35, 1.0]])
        )
        ax.scatter(*obj[rest].T, c=colour, s=0.4, depthshade=False, linewidths=0)
        ax.scatter(*obj[contact].T, c=_heat(d["gt"][contact]), s=2.0, depthshade=False, linewidths=0)
        ax.add_collection3d(Poly3DCollection(hand[d["faces"]], facecolor=(0.95, 0.75, 0.6, 0.12), edgecolor="none"))
        centre = obj.mean(0)
        toward = hand.mean(0) - centre
        ax.view_init(elev=float(np.degrees(np.arcsin(np.clip(toward[2] / (np.linalg.norm(toward) + 1e-12), -1, 1)))),
                     azim=float(np.degrees(np.arctan2(toward[1], toward[0]))))  # fmt: skip
        both = np.concatenate([obj, hand])
        half = 0.5 * float(np.ptp(both, axis=0).max())
        mid = 0.5 * (both.max(0) + both.min(0))
        for setter, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid):
            setter(m - half, m + half)
        ax.set_box_aspect((1, 1, 1), zoom=1.5)
        ax.set_proj_type("ortho")
        ax.set_axis_off()
        ax.set_title(d["name"].replace("_use_", " "), fontsize=8)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=1.0 - 0.9 / (3.2 * rows), wspace=0.0, hspace=0.1)
    fig.suptitle("Ground-truth contact (>= 0.4: orange to dark red by value; blue: observed, no contact; "
                 "dark grey: unobserved) under the stored hand (translucent)", fontsize=9)  # fmt: skip
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path


def _heat(values: np.ndarray) -> np.ndarray:
    from matplotlib import colormaps

    return colormaps["OrRd"](0.35 + 0.65 * np.clip((values - 0.4) / 0.6, 0.0, 1.0))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", type=Path)
    p.add_argument("--csv", type=Path)
    p.add_argument("--sheet", type=Path, help="contact sheet PNG")
    args = p.parse_args(argv)

    import pandas as pd
    import torch

    from hpr.bench.hand_samples import HandSamples
    from hpr.data.loading import iter_dataset
    from hpr.geometry.distances import fill_holes
    from hpr.hand.loading import load_hand_model
    from hpr.io import write_text_atomic

    hand = load_hand_model("builtin")
    fill = fill_holes(hand.f, num_vertices=hand.num_vertices)
    samples = HandSamples(hand, dtype=torch.float64)
    rows, drawings = [], []
    for ref in iter_dataset(args.data):
        row, drawing = grasp_row(ref, hand, fill, samples)
        rows.append(row)
        drawings.append(drawing)
    table = pd.DataFrame(rows)
    summary = Path(args.data) / "bench_summary.csv"
    if summary.is_file():
        from hpr.bench.make import GRASP_CLASSES
        from hpr.bench.preshapes import PRESHAPES

        made = pd.read_csv(summary)
        made["grasp"] = [f"{Path(p).parent.name}_{Path(p).name}" for p in made["path"]]
        made["grasp_class"] = [GRASP_CLASSES[PRESHAPES[s].placement] for s in made["strategy"]]
        table = table.merge(made[["grasp", "strategy", "grasp_class"]], on="grasp", how="left")
    if args.csv:
        write_text_atomic(args.csv, table.to_csv(index=False, float_format="%.3f"))
    if args.sheet:
        contact_sheet(drawings, args.sheet)
    with_class = [c for c in ("strategy", "grasp_class") if c in table]
    print(
        table[
            [
                "grasp",
                *with_class,
                "contact_share_pct",
                "num_touching_segments",
                "palm_contact",
                "thumb_contact",
                "finger_pose_from_mean_rad",
                "stored_pr_auc_pct",
                "stored_roc_auc_pct",
            ]
        ].to_string(index=False, float_format="%.2f")
    )
    numeric = table.select_dtypes("number").mean()
    print("\nmeans:", ", ".join(f"{k} {v:.2f}" for k, v in numeric.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
