"""ValidationResult rows (units in column names)."""

from __future__ import annotations

import math

import pytest

from validation.result import ValidationResult


def test_row_converts_units_only_in_named_columns():
    r = ValidationResult(
        name="s",
        held=True,
        max_translation_drift=0.0123,
        mean_translation_drift=0.004,
        max_rotation_drift=math.radians(12.0),
        static_displacement=0.021,
        sd_100_steps=0.012,
        penetration_depth=0.0015,
        intersection_volume=2.5e-6,
        tracking_error_max=0.0007,
        collision_fidelity=0.0033,
        initial_kick=7.5,
        sim_seconds=13.3,
        wall_seconds=0.5,
        warnings={"contactfull": 2},
    )
    row = r.to_row()
    assert row["max_drift_mm"] == pytest.approx(12.3)
    assert row["mean_drift_mm"] == pytest.approx(4.0)
    assert row["max_rot_drift_deg"] == pytest.approx(12.0)
    assert row["static_displacement_cm"] == pytest.approx(2.1)
    assert row["sd_cm"] == pytest.approx(1.2) and row["sd_success"] == 0.0  # DeepSimHO's success needs SD <= 1 cm
    assert row["penetration_depth_mm"] == pytest.approx(1.5)
    assert row["intersection_volume_cm3"] == pytest.approx(2.5)
    assert row["tracking_error_max_mm"] == pytest.approx(0.7)
    assert row["collision_fidelity_mm"] == pytest.approx(3.3)
    assert row["initial_kick_g"] == 7.5  # in the object's weights, i.e. in g of acceleration
    assert row["realtime_factor"] == pytest.approx(26.6)
    assert row["mujoco_warnings"] == "contactfull=2"
    assert math.isnan(row["drop_time_s"]) and math.isnan(row["force_cosine_median"])
    # Every numeric column that is not a ratio names its unit.
    unitless = {
        "name",
        "status",
        "reason",
        "verdict",
        "held",
        "static_held",
        "sd_success",
        "sim_displacement_success",
        "hand_mode",
        "num_frames",
        "realtime_factor",
        "mujoco_warnings",
    }
    for key in row:
        if key in unitless or "cosine" in key or "rel_error" in key or "auc" in key:
            continue
        assert key.rsplit("_", 1)[-1] in {"mm", "cm", "deg", "cm3", "s", "g"}, key
