"""The CommonRoad parts of the command line: ``export commonroad`` and ``plan --commonroad``.

``cli`` imports this module only for those commands, so the CommonRoad packages load only
there. A missing ``commonroad`` extra is an :class:`~dcpp_sumo.errors.InputError`.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from dcpp_sumo.errors import InputError, located

EXTRA = 'the CommonRoad tools are an optional extra: pip install "dcpp-sumo[commonroad]"'


def _require() -> None:
    try:
        import commonroad  # noqa: F401
        import commonroad_dc  # noqa: F401
    except ImportError as exc:
        raise InputError(f"{EXTRA} ({exc})") from exc


def export(source: Path, out: Path, net: Path | None, additional, force: bool) -> list:
    """Write the CommonRoad scenes of ``source`` (a run, paired or sweep folder, or the
    candidates JSON of ``dcpp-sumo plan`` on ``net``) into ``out``; returns the written ones."""
    _require()
    from dcpp_sumo.commonroad import export as writer
    from dcpp_sumo.commonroad import scenes
    from dcpp_sumo.network.segments import load_segment_map

    source = Path(source)
    if source.is_file():
        if net is None:
            raise InputError(located(source, None, "a candidates JSON needs --net"))
        found = [scenes.plan_scene(source, net, additional)]
    else:
        found = scenes.folder_scenes(source)
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        if not force:
            raise InputError(located(out, None, "exists (use --force to replace it)"))
        shutil.rmtree(out)
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    maps: dict = {}
    written = []
    for i, scene in enumerate(found):
        key = (scene.net, scene.additional)
        if key not in maps:
            maps[key] = load_segment_map(scene.net, list(scene.additional))
        written.append(writer.write_scene(scene, maps[key], tmp, i))
    tmp.mkdir(parents=True, exist_ok=True)
    if out.exists():
        out.rmdir()
    tmp.rename(out)
    return [
        w.__class__(
            out / w.folder.name,
            out / w.folder.name / w.scenario.name,
            {k: out / w.folder.name / v.name for k, v in w.solutions.items()},
            w.meta,
        )
        for w in written
    ]


def plan_request(path: Path, vehicle_length: float):
    """The planning request of a CommonRoad scenario (:mod:`~dcpp_sumo.commonroad.importer`)."""
    _require()
    from dcpp_sumo.commonroad.importer import request_of

    return request_of(Path(path), vehicle_length)
