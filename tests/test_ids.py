"""SUMO lane ids, and the ODD modifications as text for people."""

from __future__ import annotations

from dcpp_sumo.dcpp.routing import OddModification
from dcpp_sumo.ids import lane_edge, lane_index
from dcpp_sumo.terminal import modification_label, modifications_text


def test_lane_ids_split_at_the_last_underscore() -> None:
    assert (lane_edge("E0_1"), lane_index("E0_1")) == ("E0", 1)
    assert (lane_edge("-23788323#1_2"), lane_index("-23788323#1_2")) == ("-23788323#1", 2)
    assert (lane_edge(":J_3_0"), lane_index(":J_3_0")) == (":J_3", 0)  # a junction's lane
    assert lane_edge("") == ""


def test_a_modification_reads_the_same_from_a_candidate_and_from_its_json() -> None:
    mod = OddModification("solid_line", 0.0, 2)
    assert modification_label(mod) == "solid line ×2"
    as_json = {"parameter": "zone:school", "length_m": 47.4, "count": 1}
    assert modification_label(as_json) == "zone school 47 m"
    both = [{"parameter": "sidewalk", "length_m": 24.0, "count": 3}, mod]
    assert modifications_text(both) == "sidewalk 24 m ×3, solid line ×2"
    assert modifications_text([]) == "-" and modifications_text([], "nominal") == "nominal"
