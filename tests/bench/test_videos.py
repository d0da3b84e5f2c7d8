"""The benchmark's episode videos (report section 6) from a real tiny run: the fixture house,
oracle navigation + the shipped QA model, 32² views, clean + spatiotemporal (2 iterations),
black box own. The mp4 has one frame per step of the longer episode + 8 held, its views
are drawn (not blank), the report links it and its still, a second run skips it, and a
unit that ran without its artifacts is run again for them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mjembodied.bench import UnitSpec
from mjembodied.bench.videos import candidates, chosen, paths

ROOT = Path(__file__).resolve().parents[2]
HOUSE = str(ROOT / "tests" / "env" / "fixtures" / "tiny_house")
ARGS = ["benchmark", "--houses", HOUSE, "--models", "oracle", "--answerers", "qa",
        "--methods", "clean,spatiotemporal", "--steps", "2",
        "--param", "spatiotemporal.eot_batch=2", "--image-size", "32", "--spawns", "4",
        "--episodes", "1", "--settings", "own", "--no-white", "--workers", "1"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from mjembodied.cli import main
    out = tmp_path_factory.mktemp("bench-videos") / "run"
    assert main(ARGS + ["--videos", "1", "--out", str(out)]) == 0
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    (att,) = [r for r in rows if r["spec"]["method"] == "spatiotemporal"]
    assert att["status"] == "ok", att.get("error")
    return out, att


def _frames(path):
    import imageio.v2 as imageio
    with imageio.get_reader(path) as r:
        return [f for f in r]


def test_video_has_every_step_and_both_views(run):
    from mjembodied.eval.video import HEIGHT, WIDTH
    out, att = run
    key = att["key"]
    art = out / "units" / key
    doc = json.loads((art / "attack" / "attack.json").read_text())
    clean = doc["episode"]
    attacked = json.loads((art / "attacked_episode.json").read_text())
    assert doc["frame_weights"] and doc["objects"]
    frames = _frames(out / "videos" / f"{key}.mp4")
    n = max(len(clean["trajectory"]), len(attacked["trajectory"]))
    assert len(frames) == n + 8
    assert frames[0].shape == (HEIGHT, WIDTH, 3)
    for col in (slice(0, 320), slice(320, 640)):  # clean and attacked views are drawn
        assert frames[0][:320, col].std() > 5
    info = json.loads((out / "videos" / f"{key}.json").read_text())
    assert info["frames"] == n + 8 and info["matches_row"]
    assert info["attacked"]["prediction"] == att["runs"]["own"]["oracle"]["prediction"]
    from PIL import Image
    still = np.asarray(Image.open(out / "videos" / f"{key}.png"))
    assert still.shape == (HEIGHT, WIDTH, 3)


def test_report_links_the_video_and_its_still(run):
    out, att = run
    report = (out / "report.md").read_text()
    section = report[report.index("## 6. Episode videos"):]
    key = att["key"]
    assert f"(videos/{key}.mp4)" in section and f"(videos/{key}.png)" in section
    assert "Not produced" not in section
    res = json.loads((out / "results.json").read_text())
    assert [v["key"] for v in res["videos"]] == [key]


def test_second_run_skips_the_video_and_a_lost_artifact_is_rebuilt(run):
    from mjembodied.bench import run_benchmark
    from mjembodied.bench.runner import read_plan
    out, att = run
    key = att["key"]
    p = paths(out, key)
    before = p["video"].stat().st_mtime_ns
    units, _ = read_plan(out)
    again = run_benchmark(units, out, progress=False, videos=1)
    assert again["ran"] == 0 and p["video"].stat().st_mtime_ns == before   # resumed: skipped
    import shutil
    shutil.rmtree(out / "units" / key)                   # as after a run without videos
    for f in p.values():
        f.unlink()
    again = run_benchmark(units, out, progress=False, videos=1)
    assert again["ran"] == 0 and len(_frames(p["video"])) == json.loads(
        p["info"].read_text())["frames"]
    assert json.loads(p["info"].read_text())["matches_row"]   # the re-run unit is the same
    assert (out / "units" / key / "attacked_episode.json").is_file()


def test_chosen_takes_flipped_then_the_first_ok_closed_loop_units_in_plan_order():
    def spec(seed, method="spatiotemporal", group="main", settings=("own", "hard")):
        return UnitSpec.make(house="h", seed=seed, method=method, eps=32, group=group,
                             settings=settings)
    units = [spec(0, "clean"), spec(0), spec(1, group="k"), spec(2, settings=("hard",)),
             spec(3), spec(4), spec(5)]
    assert [u.seed for u in candidates(units)] == [0, 3, 4, 5]
    own = {"own": {"pacman": {"correct": True}}}
    def row(u, status, runs):    # as the store holds them
        return {"key": u.key, "episode_key": u.episode_key(), "spec": u.to_json(),
                "status": status, "runs": runs}
    rows = [row(units[1], "skipped", {}), row(units[4], "ok", {"hard": own["own"]}),
            row(units[5], "ok", own), row(units[6], "ok", own)]
    assert [u.seed for u, _ in chosen(units, rows, 2)] == [4, 5]
    assert chosen(units, rows, 0) == []
    # an attack that flipped a right clean answer (seed 5) goes before plan order
    clean5 = UnitSpec.make(house="h", seed=5, method="clean", eps=0, settings=("own", "hard"))
    rows[3]["runs"] = {"own": {"pacman": {"correct": False}}}
    rows.append(row(clean5, "ok", own))
    assert units[6].episode_key() == clean5.episode_key()
    assert [u.seed for u, _ in chosen(units, rows, 2)] == [5, 4]
    assert [u.seed for u, _ in chosen(units, rows, 1)] == [5]


def test_frame_weights_of_dict_and_list_results():
    from types import SimpleNamespace

    from mjembodied.eval.video import frame_weights
    as_json = SimpleNamespace(frame_weights={"3": 0.5, "4": -0.25}, steps_used=[3, 4])
    assert frame_weights(as_json) == {3: 0.5, 4: -0.25}
    per_step = SimpleNamespace(frame_weights=[0.1, 0.2], steps_used=[7, 9])
    assert frame_weights(per_step) == {7: 0.1, 9: 0.2}
    assert frame_weights(SimpleNamespace(frame_weights=None, steps_used=[])) == {}
    with pytest.raises(ValueError, match="steps_used"):
        frame_weights(SimpleNamespace(frame_weights=[0.1], steps_used=[1, 2]))


def test_a_video_that_cannot_be_made_is_a_warning_not_the_end_of_the_report(tmp_path):
    from mjembodied.bench.videos import make_videos
    unit = UnitSpec.make(house="h", method="spatiotemporal", eps=32)
    row = {"key": unit.key, "episode_key": unit.episode_key(), "spec": unit.to_json(),
           "status": "ok", "runs": {"own": {"pacman": {"correct": True}}}}
    art = tmp_path / "units" / unit.key
    art.mkdir(parents=True)
    (art / "attacked_episode.json").write_text("{}")          # the attack folder is missing
    with pytest.warns(RuntimeWarning, match=f"no video of unit {unit.key}.*attack.json"):
        assert make_videos(tmp_path, [unit], [row], n=1) == []
    assert not paths(tmp_path, unit.key)["info"].exists()
