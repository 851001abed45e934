"""ODD profiles: loading, layering, validation messages, zones and classification."""

from __future__ import annotations

import pytest

from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, update_map
from dcpp_sumo.errors import InputError
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS, ROOT

PROFILES = ROOT / "odd_profiles"


def write(tmp_path, text, name="p.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_bundled_profiles_load():
    paper = odd.load_profile(PROFILES / "paper.toml")
    order = sorted(paper.parameters.values(), key=lambda p: -p.preference)
    assert [p.name for p in order] == ["bus_lane", "parking", "sidewalk", "off_road", "solid_line"]
    assert paper.k == 3 and paper.target_distance == 30.0
    urban = odd.load_profile(PROFILES / "urban.toml")
    assert {"opposite_lane", "shoulder", "bike_lane", "bus_stop"} <= set(urban.parameters)
    assert urban.parameters["sidewalk"].max_speed == pytest.approx(2.8)
    assert set(urban.parameters) - set(
        odd.load_profile(PROFILES / "no_sidewalk.toml").parameters
    ) == {"sidewalk"}
    assert not odd.load_profile(PROFILES / "nominal.toml").parameters


def test_layering_overrides_the_base(tmp_path):
    child = write(
        tmp_path,
        f'extends = "{PROFILES / "paper.toml"}"\n'
        "[parameters.sidewalk]\npreference = 9.0\n[routing]\nk = 5\n",
    )
    profile = odd.load_profile(child)
    assert profile.preference("sidewalk") == 9.0 and profile.preference("bus_lane") == 5.0
    assert profile.k == 5 and profile.name == "p"


def test_profiles_are_immutable():
    profile = odd.load_profile(PROFILES / "paper.toml")
    with pytest.raises(AttributeError):
        profile.k = 4  # type: ignore[misc]
    with pytest.raises(TypeError):
        profile.parameters["x"] = None  # type: ignore[index]


@pytest.mark.parametrize(
    ("text", "key", "reason"),
    [
        ("colour = 1\n", "colour", "unknown key (valid: description, extends, name"),
        (
            "[parameters.lava]\npreference = 1\n",
            "parameters.lava",
            "unknown parameter (valid: bus_lane",
        ),
        (
            "[parameters.sidewalk]\npreference = 0\n",
            "parameters.sidewalk.preference",
            "must be > 0",
        ),
        (
            "[parameters.sidewalk]\npreference = -1\n",
            "parameters.sidewalk.preference",
            "must be > 0",
        ),
        (
            "[parameters.sidewalk]\ncategory = 'physical_infrastructure'\n",
            "parameters.sidewalk.preference",
            "missing",
        ),
        (
            "[parameters.sidewalk]\npreference = 1\ncolour = 2\n",
            "parameters.sidewalk.colour",
            "unknown key",
        ),
        (
            "[parameters.sidewalk]\npreference = 1\ncategory = 'x'\n",
            "parameters.sidewalk.category",
            "unknown category",
        ),
        ("[routing]\nw1 = -1\n", "routing.w1", "must be >= 0"),
        ("[routing]\nw2 = 'a'\n", "routing.w2", "expected a number"),
        ("[routing]\nw1 = nan\n", "routing.w1", "expected a number, got nan"),
        ("nominal = 5\n", "nominal", "expected a table"),
        ("[routing]\nk = 0\n", "routing.k", "integer >= 1"),
        ("[routing]\ndistinct_share = 1.5\n", "routing.distinct_share", "must be <= 1, got 1.5"),
        ("[routing]\nk = 1.5\n", "routing.k", "integer >= 1"),
        ("[nominal]\nattributes = ['flying']\n", "nominal.attributes", "unknown attribute"),
        ("remove = ['sidewalk']\n", "remove", "not a parameter of the base"),
        (
            "[[zones]]\npolygon = [[0, 0], [1, 1]]\nforbidden = true\n",
            "zones[0].polygon",
            "not a valid polygon",
        ),
        (
            "[[zones]]\npolygon = [[0, 0], [1, 1], [1, 0], [0, 1]]\nforbidden = true\n",
            "zones[0].polygon",
            "self-intersection",
        ),
        (
            "[[zones]]\npolygon = [[0, 0], [1, 0], [1, 1]]\n",
            "zones[0]",
            "either forbidden = true or a preference",
        ),
        (
            "[[zones]]\npolygon = [[0, 0], [1, 0], [1, 1]]\ncrs = 'utm'\nforbidden = true\n",
            "zones[0].crs",
            "unknown coordinate system 'utm' (valid: lonlat, net_xy)",
        ),
        ("name = \n", None, "not valid TOML"),
    ],
)
def test_validation_names_file_key_and_reason(tmp_path, text, key, reason):
    path = write(tmp_path, text)
    with pytest.raises(InputError) as info:
        odd.load_profile(path)
    message = str(info.value)
    assert message.startswith(str(path))
    if key:
        assert f": {key}: " in message
    assert reason in message


def test_missing_base_and_cycles(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        odd.load_profile(write(tmp_path, 'extends = "nope.toml"\n'))
    write(tmp_path, 'extends = "b.toml"\n', "a.toml")
    write(tmp_path, 'extends = "a.toml"\n', "b.toml")
    with pytest.raises(InputError, match="cycle"):
        odd.load_profile(tmp_path / "a.toml")


@pytest.fixture(scope="module")
def urban_street():
    folder = NETWORKS / "urban_street"
    return load_segment_map(folder / "net.net.xml", [folder / "urban_street.add.xml"])


def test_classification(urban_street):
    classes = odd.classify(urban_street, odd.load_profile(PROFILES / "paper.toml"))
    assert classes["E0_1"] == "nominal" and classes[":J1_0_0"] in ("nominal", "extended")
    assert classes["E1_1"] == "extended"  # bus lane
    assert classes["E0_0"] == "extended"  # sidewalk
    assert classes["busStop:bs_E1"] == "outside"  # not in the paper's O+
    nominal = odd.classify(urban_street, odd.NOMINAL)
    assert nominal["E1_1"] == "outside" and nominal["E0_0"] == "outside"


def test_zones_forbid_and_prefer(tmp_path, urban_street):
    forbidden = write(
        tmp_path,
        f'extends = "{PROFILES / "paper.toml"}"\n[[zones]]\nname = "school"\n'
        "polygon = [[140, -20], [260, -20], [260, -4.5], [140, -4.5]]\n"
        "forbidden = true\n",
    )
    area = calculate_drivable_area(
        urban_street, update_map(urban_street, []), odd.load_profile(forbidden)
    )
    assert not area.usable("E1_1") and not area.usable("E1_0")  # inside the school zone
    assert area.usable("E1_3")
    preferred = write(
        tmp_path,
        f'extends = "{PROFILES / "paper.toml"}"\n[[zones]]\nname = "calm"\n'
        "polygon = [[140, -20], [260, -20], [260, -4.5], [140, -4.5]]\n"
        "preference = 2.0\n",
        "q.toml",
    )
    area = calculate_drivable_area(
        urban_street, update_map(urban_street, []), odd.load_profile(preferred)
    )
    assert area.preference["E1_1"] == pytest.approx(5.0 + 2.0)
    assert "zone:calm" in area.params["E1_1"]


def test_zone_outside_the_network_and_lonlat_without_projection(tmp_path, urban_street):
    far = write(
        tmp_path,
        "[[zones]]\nname = 'moon'\npolygon = [[1e6, 1e6], [1000010, 1e6], "
        "[1e6, 1000010]]\nforbidden = true\n",
    )
    with pytest.raises(InputError, match="zones moon: polygon lies outside the network"):
        calculate_drivable_area(urban_street, update_map(urban_street, []), odd.load_profile(far))
    geo = write(
        tmp_path,
        "[[zones]]\nname = 'g'\ncrs = 'lonlat'\npolygon = [[11, 48], [11.1, 48], "
        "[11, 48.1]]\nforbidden = true\n",
        "g.toml",
    )
    with pytest.raises(InputError, match="has no projection"):
        calculate_drivable_area(urban_street, update_map(urban_street, []), odd.load_profile(geo))
