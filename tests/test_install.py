"""Installs that work anywhere: the bundled data through dcpp_sumo.resources, in the clone and
in a built wheel (the wheel tests are slow: they build it, and run the demo from it)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from email.parser import HeaderParser
from importlib import metadata
from pathlib import Path

import pytest

from dcpp_sumo import resources
from dcpp_sumo.errors import InputError
from dcpp_sumo.study.scenario import load_scenario
from tests.conftest import ROOT

SOURCES = ("pyproject.toml", "README.md", "LICENSE", "dcpp_sumo", *resources.KINDS)
"""What a wheel is built from (an sdist's content)."""
SHARED = "../../shared/"
"""The real-city scenarios name their nets beside the repository; they are not bundled."""


def _bundled_files() -> list[Path]:
    """Every data file of the bundled folders, relative to the repository."""
    return sorted(
        p.relative_to(ROOT)
        for kind in resources.KINDS
        for p in (ROOT / kind).rglob("*")
        if p.is_file() and p.suffix != ".pyc" and "__pycache__" not in p.parts
    )


def _real_city(path: Path) -> bool:
    return SHARED in path.read_text(encoding="utf-8")


# --- the clone -------------------------------------------------------------------------------


def test_a_clone_reads_the_top_level_folders():
    assert resources.source_checkout() == ROOT
    assert resources.data_root() == ROOT
    for kind in resources.KINDS:
        assert resources.folder(kind) == ROOT / kind


def test_every_bundled_file_is_found_by_name():
    scenarios = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))
    assert resources.names("scenarios") == scenarios
    for name in resources.names("scenarios"):
        assert resources.scenario(name) == ROOT / "scenarios" / f"{name}.toml"
    for name in resources.names("sweeps"):
        assert resources.sweep(name) == ROOT / "sweeps" / f"{name}.toml"
    for name in resources.names("odd_profiles"):
        assert resources.profile(name) == ROOT / "odd_profiles" / f"{name}.toml"
    nets = sorted(p.parent.name for p in (ROOT / "networks").glob("*/net.net.xml"))
    assert resources.names("networks") == nets and "two_way_single" in nets
    assert (resources.network("two_way_single") / "net.net.xml").is_file()


def test_every_bundled_scenario_on_a_bundled_net_loads():
    loaded = []
    for name in resources.names("scenarios"):
        path = resources.scenario(name)
        if not _real_city(path):
            loaded.append(load_scenario(path).name)
    assert {"two_way_single", "urban_street", "grid_town"} <= set(loaded)


@pytest.mark.parametrize(
    ("kind", "call", "message"),
    [
        ("scenarios", resources.scenario, "two_way: no bundled scenario of that name (bundled: "),
        ("networks", resources.network, "town: no bundled network of that name (bundled: "),
        ("odd_profiles", resources.profile, "city: no bundled ODD profile of that name"),
        ("sweeps", resources.sweep, "big: no bundled sweep of that name (bundled: "),
    ],
)
def test_an_unknown_name_lists_the_bundled_ones(kind, call, message):
    name = message.split(":")[0]
    with pytest.raises(InputError) as info:
        call(name)
    assert str(info.value).startswith(message)
    assert all(n in str(info.value) for n in resources.names(kind))


# --- a wheel ---------------------------------------------------------------------------------


def _can_build_offline() -> bool:
    """setuptools new enough for pyproject's build-system (no download needed)."""
    try:
        major = int(metadata.version("setuptools").split(".")[0])
    except metadata.PackageNotFoundError:
        return False
    return major >= 77


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel built from a copy of the sources (no build/ folder in the clone)."""
    src = tmp_path_factory.mktemp("src")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=ignore)
        else:
            shutil.copy2(ROOT / name, src / name)
    out = tmp_path_factory.mktemp("wheel")
    cmd = [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(out)]
    if _can_build_offline():
        cmd.append("--no-build-isolation")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=src)
    assert proc.returncode == 0, proc.stderr
    (built,) = out.glob("dcpp_sumo-*.whl")
    return built


@pytest.mark.slow
def test_the_wheel_holds_the_package_the_data_and_the_license(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for path in _bundled_files():
        assert f"dcpp_sumo/data/{path.as_posix()}" in names, path
    for module in (ROOT / "dcpp_sumo").rglob("*.py"):
        if "__pycache__" not in module.parts:
            assert module.relative_to(ROOT).as_posix() in names, module  # every subpackage
    for page in (ROOT / "dcpp_sumo" / "console" / "static").iterdir():  # the console's page
        assert page.relative_to(ROOT).as_posix() in names, page
    dist = next(n.split("/")[0] for n in names if n.endswith(".dist-info/METADATA"))
    assert f"{dist}/licenses/LICENSE" in names
    meta = HeaderParser().parsestr(zipfile.ZipFile(wheel).read(f"{dist}/METADATA").decode("utf-8"))
    assert meta["License-Expression"] == "EPL-2.0" and meta["Requires-Python"] == ">=3.11"
    assert meta.get_all("Classifier") and meta.get_all("Project-URL")


INSTALLED = """
import json, sys
sys.path.insert(0, sys.argv[1])
import dcpp_sumo
from dcpp_sumo import resources
from dcpp_sumo.errors import InputError
from dcpp_sumo.study.scenario import load_scenario
found = {"package": dcpp_sumo.__file__, "root": str(resources.data_root()),
         "checkout": resources.source_checkout(), "scenarios": {}}
for name in resources.names("scenarios"):
    try:
        found["scenarios"][name] = str(load_scenario(resources.scenario(name)).network.net)
    except InputError as exc:
        found["scenarios"][name] = "error: " + str(exc)
print(json.dumps(found))
"""


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    """The wheel unpacked as pip installs a pure-Python wheel (its files, as they are)."""
    site = tmp_path_factory.mktemp("site")
    zipfile.ZipFile(wheel).extractall(site)
    return site


@pytest.mark.slow
def test_an_installed_wheel_finds_every_bundled_scenario(installed, tmp_path):
    proc = subprocess.run([sys.executable, "-c", INSTALLED, str(installed)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300, check=True)  # fmt: skip
    found = json.loads(proc.stdout)
    data = installed / "dcpp_sumo" / "data"
    assert Path(found["package"]).parent == installed / "dcpp_sumo"
    assert found["root"] == str(data) and found["checkout"] is None
    assert sorted(found["scenarios"]) == resources.names("scenarios")
    for name, net in found["scenarios"].items():
        if _real_city(resources.scenario(name)):  # their nets lie beside a clone only
            assert net.startswith("error: ") and "file not found" in net, net
        else:
            assert Path(net).is_relative_to(data / "networks"), net


@pytest.mark.slow
def test_an_installed_wheel_runs_the_demo_from_another_folder(installed, tmp_path):
    script = (
        "import sys; sys.path.insert(0, sys.argv[1]); from dcpp_sumo.cli import main; "
        "sys.exit(main(['demo', '--out', 'demo_out']))"
    )
    proc = subprocess.run([sys.executable, "-c", script, str(installed)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "demo_out" / "report.html").stat().st_size > 0
    assert "demo: report: demo_out/report.html" in proc.stdout
    assert not any(installed.rglob("demo_out"))  # nothing written into the package
