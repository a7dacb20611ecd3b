"""``stoneline studio``: its HTTP API, with an in-process client (aiohttp's test server)."""

from __future__ import annotations

import asyncio
import json
import os
import re
import time
from importlib.resources import files

import numpy as np
import pytest
from conftest import cube, xyz_ply

pytest.importorskip("aiohttp")
from aiohttp.test_utils import TestClient, TestServer  # noqa: E402

from stoneline.cli import main  # noqa: E402
from stoneline.studio.jobs import Studio  # noqa: E402
from stoneline.studio.server import make_app  # noqa: E402

pytestmark = pytest.mark.slow  # a slow module: pytest -m "not slow" leaves it out


def run(root, scenario, **kw):
    """Run ``scenario(client)`` against a studio on ``root``."""
    async def go():
        studio = Studio(root, **kw)
        async with TestClient(TestServer(make_app(studio))) as client:
            return await scenario(client)

    return asyncio.run(go())


async def wait_done(client, job_id, timeout=240.0):
    t = time.monotonic()
    while time.monotonic() - t < timeout:
        st = await (await client.get(f"/api/jobs/{job_id}")).json()
        if st["state"] != "running":
            return st
        await asyncio.sleep(0.1)
    raise AssertionError(f"job {job_id} still running after {timeout} s: {st}")


def paths_of(svg: str, layer: str) -> list[str]:
    (group,) = re.findall(rf'inkscape:label="{layer}"[^>]*>(.*?)</g>', svg, re.S)
    return re.findall(r"<path [^>]*/>", group)


def test_open_the_demo_delete_a_line_and_export_what_draw_edits_gives(tmp_path):
    async def scenario(client):
        assert (await client.get("/")).status == 200
        r = await client.post("/api/jobs", json={"path": "@demo"})
        assert r.status == 201
        job = (await r.json())["id"]
        st = await wait_done(client, job)
        assert st["state"] == "done" and st["progress"] == 1.0, st
        lines = await (await client.get(f"/api/jobs/{job}/lines")).json()
        ridges = [ln for ln in lines if ln["kind"] == "ridge"]
        assert ridges and all(len(ln["points"]) >= 2 and len(ln["points"][0]) == 3 for ln in lines)
        svg = await (await client.get(f"/api/jobs/{job}/sheet.svg")).text()
        before = paths_of(svg, "RIDGE")
        # the ridge drawn in the most pieces: deleting it must take every one of them away
        target = max(ridges, key=lambda ln: sum(f'stoneline:line="{ln["id"]}"' in p for p in before))["id"]
        runs = sum(f'stoneline:line="{target}"' in p for p in before)
        assert runs >= 1
        r = await client.post(f"/api/jobs/{job}/edits", json={"remove": [target]})
        assert r.status == 200 and (await r.json())["remove"] == [target]
        after = paths_of(await (await client.get(f"/api/jobs/{job}/sheet.svg")).text(), "RIDGE")
        assert len(after) == len(before) - runs
        assert not any(target in p for p in after)
        got = {}
        for name in ("drawing.svg", "drawing.pdf", "drawing.dxf", "drawing.png", "lines.ply", "edits.json"):
            r = await client.get(f"/api/jobs/{job}/files/{name}")
            assert r.status == 200, name
            got[name] = await r.read()
        assert json.loads(got["edits.json"])["remove"] == [target]
        # export into a folder under the root
        r = await client.post(f"/api/jobs/{job}/export", json={"folder": "export"})
        assert r.status == 200, await r.text()
        # restore it: back as it was
        await client.post(f"/api/jobs/{job}/edits", json={"restore": [target]})
        again = paths_of(await (await client.get(f"/api/jobs/{job}/sheet.svg")).text(), "RIDGE")
        assert len(again) == len(before)
        return got

    got = run(tmp_path, scenario)
    for name, data in got.items():
        assert (tmp_path / "export" / name).read_bytes() == data, name
    # the command line with the same edits gives the same bytes
    (tmp_path / "edits.json").write_bytes(got["edits.json"])
    scan = str(files("stoneline") / "data" / "lion_takanawa_94k.ply")
    assert main(["draw", scan, "-o", str(tmp_path / "cli"), "-q", "--units", "m",
                 "--edits", str(tmp_path / "edits.json")]) == 0
    for name, data in got.items():
        assert (tmp_path / "cli" / name).read_bytes() == data, name


def test_a_new_sensitivity_reruns_from_the_score_only(tmp_path):
    xyz_ply(tmp_path / "cube.ply", cube(np.random.default_rng(3), 20000))

    async def scenario(client):
        job = (await (await client.post("/api/jobs", json={"path": "cube.ply"})).json())["id"]
        first = await wait_done(client, job)
        assert first["state"] == "done" and first["ran"][0] == "voxels"
        r = await client.post(f"/api/jobs/{job}/options", json={"options": {"sigma": 2.5}})
        assert r.status == 200
        st = await wait_done(client, job)
        assert st["state"] == "done" and st["ran"][0] == "score" and "neighbors" not in st["ran"]
        assert st["options"] == {"sigma": 2.5}
        r = await client.post(f"/api/jobs/{job}/options", json={"options": {"scale": "1:20", "paper": "A3"}})
        st = await wait_done(client, job)
        assert st["state"] == "done" and st["ran"] == [], st  # the drawing only
        bad = await client.post(f"/api/jobs/{job}/options", json={"options": {"sigma": -1}})
        assert bad.status == 400 and "sigma" in (await bad.json())["error"]
        bad = await client.post(f"/api/jobs/{job}/options", json={"options": {"colour": 1}})
        assert bad.status == 400 and "unknown setting 'colour'" in (await bad.json())["error"]

    run(tmp_path, scenario)


def test_paths_that_leave_the_root_are_refused(tmp_path):
    root = tmp_path / "root"
    root.mkdir()
    outside = xyz_ply(tmp_path / "outside.ply", cube(np.random.default_rng(1), 2000))
    os.symlink(outside, root / "link.ply")
    os.symlink(tmp_path, root / "up")

    async def scenario(client):
        for path in ("../outside.ply", str(outside), "link.ply", "up/outside.ply", "/etc/passwd"):
            r = await client.post("/api/jobs", json={"path": path})
            assert r.status == 403, (path, r.status)
            assert "error" in await r.json()
        r = await client.get("/api/files", params={"dir": ".."})
        assert r.status == 403
        listing = await (await client.get("/api/files")).json()
        assert listing["files"] == [] and listing["folders"] == []  # the links out are not listed
        assert (await client.post("/api/jobs", json={"path": "missing.ply"})).status == 404
        assert (await client.get("/api/jobs/nope")).status == 404
        assert (await client.get("/api/jobs/nope/lines")).status == 404
        assert (await client.post("/api/jobs", data=b"not json")).status == 400
        assert (await client.get("/static/../../jobs.py")).status == 404

    run(root, scenario)


def test_a_bad_file_and_an_oversize_upload_are_said_clearly(tmp_path):
    (tmp_path / "broken.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n")

    async def scenario(client):
        job = (await (await client.post("/api/jobs", json={"path": "broken.ply"})).json())["id"]
        st = await wait_done(client, job)
        assert st["state"] == "error" and "broken.ply" in st["error"]
        r = await client.get(f"/api/jobs/{job}/lines")
        assert r.status == 409 and "error" in (await r.json())["error"]
        big = await client.post("/api/upload", params={"name": "big.ply"}, data=b"x" * 5000)
        assert big.status == 413
        wrong = await client.post("/api/upload", params={"name": "notes.exe"}, data=b"x")
        assert wrong.status == 400
        # an upload within the limit becomes a job, written under a temporary folder, not the root
        data = (tmp_path / "broken.ply").read_bytes()
        up = await client.post("/api/upload", params={"name": "small.ply"}, data=data)
        assert up.status == 201
        st = await wait_done(client, (await up.json())["id"])
        assert st["state"] == "error" and "small.ply" in st["error"]
        assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.ply"]
        job_lines = await client.get(f"/api/jobs/{job}/files/secret.txt")
        assert job_lines.status == 404

    run(tmp_path, scenario, max_upload=4096)


def test_export_outside_the_root_is_refused_and_an_input_is_never_overwritten(tmp_path):
    xyz_ply(tmp_path / "cube.ply", cube(np.random.default_rng(2), 15000))

    async def scenario(client):
        job = (await (await client.post("/api/jobs", json={"path": "cube.ply"})).json())["id"]
        assert (await wait_done(client, job))["state"] == "done"
        assert (await client.post(f"/api/jobs/{job}/export", json={"folder": "../out"})).status == 403
        r = await client.post(f"/api/jobs/{job}/export", json={"folder": "cube.ply"})
        assert r.status == 409
        bad = await client.post(f"/api/jobs/{job}/edits", json={"remove": ["L0123456789ab"]})
        assert bad.status == 400 and "no line" in (await bad.json())["error"]

    run(tmp_path, scenario)
    assert (tmp_path / "cube.ply").stat().st_size > 0


def test_a_cancelled_run_stops_and_a_rerun_starts_it_again(tmp_path):
    """Runs are bounded (one at a time here): the second job waits, is cancelled while it waits, runs on asking."""
    xyz_ply(tmp_path / "a.ply", cube(np.random.default_rng(4), 20000))
    xyz_ply(tmp_path / "b.ply", cube(np.random.default_rng(5), 20000))

    async def scenario(client):
        a = (await (await client.post("/api/jobs", json={"path": "a.ply"})).json())["id"]
        b = (await (await client.post("/api/jobs", json={"path": "b.ply"})).json())["id"]
        assert (await (await client.get(f"/api/jobs/{b}")).json())["stage"] == "queued"
        await client.post(f"/api/jobs/{b}/cancel")
        assert (await wait_done(client, a))["state"] == "done"
        st = await wait_done(client, b)
        assert st["state"] == "error" and st["error"] == "cancelled"
        assert (await client.get(f"/api/jobs/{b}/lines")).status == 409
        await client.post(f"/api/jobs/{b}/options", json={"options": {}})
        assert (await wait_done(client, b))["state"] == "done"
        assert len(await (await client.get("/api/jobs")).json()) == 2  # what a second tab lists

    run(tmp_path, scenario, max_running=1)


def test_a_catalogue_find_reviewed_and_exported_updates_its_row(tmp_path):
    import csv

    rng = np.random.default_rng(3)
    (tmp_path / "finds").mkdir()
    xyz_ply(tmp_path / "finds" / "box.ply", cube(rng, 12000))
    assert main(["catalogue", str(tmp_path / "finds"), "-o", str(tmp_path / "cat"), "--units", "mm", "-q"]) == 0
    before = json.loads((tmp_path / "cat" / "catalogue.json").read_text())["rows"][0]["lines"]

    async def scenario(client):
        (cat,) = await (await client.get("/api/catalogues")).json()
        (find,) = cat["finds"]
        assert cat["folder"] == "cat" and find["scan"] == "finds/box.ply" and find["folder"] == "cat/box"
        r = await client.post("/api/jobs", json={"path": find["scan"], "options": {"units": find["units"]}})
        job = (await r.json())["id"]
        assert (await wait_done(client, job))["state"] == "done"
        lines = await (await client.get(f"/api/jobs/{job}/lines")).json()
        assert len(lines) == before
        await client.post(f"/api/jobs/{job}/edits", json={"remove": [lines[0]["id"]]})
        r = await client.post(f"/api/jobs/{job}/export", json={"folder": find["folder"]})
        assert r.status == 200
        return (await r.json())["catalogue_row"]

    row = run(tmp_path, scenario)
    assert row["lines"] == before - 1 and row["edited"] is True
    with open(tmp_path / "cat" / "catalogue.csv", newline="") as f:
        assert int(next(csv.DictReader(f))["lines"]) == before - 1
    assert (tmp_path / "cat" / "box" / "edits.json").exists()
    # a rerun keeps the corrected find: its stamp still matches
    assert main(["catalogue", str(tmp_path / "finds"), "-o", str(tmp_path / "cat"), "--units", "mm", "-q"]) == 0
    assert json.loads((tmp_path / "cat" / "catalogue.json").read_text())["rows"][0]["lines"] == before - 1
