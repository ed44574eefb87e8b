"""The YAML subset reader DexYCB's files are read with."""

from __future__ import annotations

import pytest

from hpr.data.yaml_subset import parse_yaml_subset
from hpr.errors import HprError


def test_yaml_subset_reads_pyyaml_styles():
    text = (
        "# comment\n---\nextrinsics: '2020_1'   # trailing\nnum_frames: 72\nscale: -1.5e-3\n"
        "mano_sides:\n- right\nserials:\n  - '0123'\n  - \"x#y\"\nflag: true\nnothing: null\n"
        "nested:\n  inner: [1, 2,\n    3.5, [4, 5]]\n  empty: []\n"
    )
    assert parse_yaml_subset(text, "t") == {
        "extrinsics": "2020_1", "num_frames": 72, "scale": -1.5e-3, "mano_sides": ["right"],
        "serials": ["0123", "x#y"], "flag": True, "nothing": None,
        "nested": {"inner": [1, 2, 3.5, [4, 5]], "empty": []},
    }  # fmt: skip


@pytest.mark.parametrize(
    "text", ["a: &x 1\n", "a: {b: 1}\n", "a: |\n  text\n", "a: [1, 2\n", "a: 1\na: 2\n", "- a: 1\n", "a: 1\n  b: 2\n"]
)
def test_yaml_subset_refuses_what_it_does_not_read(text):
    with pytest.raises(HprError) as exc:
        parse_yaml_subset(text, "file.yml")
    assert str(exc.value).startswith("file.yml: line ")
