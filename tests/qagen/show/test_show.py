"""qagen show: pages of real episodes (ALFRED valid_seen replayed here, questions from the committed
release), what they say about visibility under both replay rules, and how a real headless Chromium
shows them."""

from __future__ import annotations

import dataclasses
import io
import re
from html.parser import HTMLParser
from pathlib import Path

import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from PIL import Image, ImageStat
from typer.testing import CliRunner

from qagen.cli import app
from qagen.plumbing.releases import newest_release
from qagen.show import viewer as show
from qagen.show.page import RULE_NEAR, RULE_NONE, render, scene_objects

from ..shard_edit import split_table

ROOT = Path(__file__).resolve().parents[3]
# the newest committed release (a folder like v7.tmp that `make release` is writing is none)
RELEASE = newest_release(ROOT / "releases")
KITCHEN = "trial_T20190906_211222_551053"  # FloorPlan11: knife, slice an apple, microwave, garbage can
BATHROOM = "trial_T20190906_162502_940304"  # FloorPlan405: a cloth from a cabinet into the bathtub

pytestmark = pytest.mark.alfred


@pytest.fixture(scope="module")
def replay_dir(alfred, tmp_path_factory) -> Path:
    from replay import run_replay

    out = tmp_path_factory.mktemp("replay")
    run_replay(["valid_seen"], out, alfred=alfred, backend="geometry", workers=1, progress=False)
    return out


@pytest.fixture(scope="module")
def sources(replay_dir, alfred) -> show.Sources:
    return show.Sources(RELEASE, replay_dir, alfred.path)


@pytest.fixture(scope="module")
def kitchen(sources) -> show.EpisodeInputs:
    return sources.load("valid_seen", [KITCHEN])[KITCHEN]


def _release_rows(eid: str) -> list[dict]:
    """The episode's rows of the release and of every config it carries (extended/)."""
    from qagen.release.configs import config_folders

    rows = []
    for folder in [RELEASE, *config_folders(RELEASE).values()]:
        t = split_table(folder, "valid_seen")
        rows += t.filter(pc.equal(t.column("episode_id"), eid)).to_pylist()
    return rows


class _Rows(HTMLParser):
    """Text of every element carrying data-qid, and the chips of #visible."""

    def __init__(self):
        super().__init__()
        self.rows: dict[str, str] = {}
        self.chips: list[str] = []
        self._qid: list[tuple[str, int]] = []
        self._depth = 0
        self._in_visible = 0
        self._chip = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self._depth += 1
        if "data-qid" in a:
            self._qid.append((a["data-qid"], self._depth))
            self.rows[a["data-qid"]] = ""
        if a.get("id") == "visible":
            self._in_visible = self._depth
        self._chip = bool(self._in_visible and "chip" in (a.get("class") or ""))
        if self._chip:
            self.chips.append("")

    def handle_endtag(self, tag):
        if self._qid and self._qid[-1][1] == self._depth:
            self._qid.pop()
        if self._in_visible == self._depth:
            self._in_visible = 0
        self._chip = False
        self._depth -= 1

    def handle_data(self, data):
        for qid, _ in self._qid:
            self.rows[qid] += data
        if self._chip:
            self.chips[-1] += data


def _parse(dom: str) -> _Rows:
    p = _Rows()
    p.feed(dom)
    return p


def test_resolve_by_id_task_path_and_trial(sources):
    tp = sources.index("valid_seen").filter(
        pc.equal(sources.index("valid_seen").column("episode_id"), KITCHEN)
    )
    task_path = tp.column("task_path")[0].as_py()
    assert sources.resolve(KITCHEN) == ("valid_seen", KITCHEN)
    assert sources.resolve(task_path) == ("valid_seen", KITCHEN)
    assert sources.resolve(task_path.rsplit("/", 1)[1], "valid_seen") == ("valid_seen", KITCHEN)
    with pytest.raises(show.ShowError, match="not among the replayed episodes"):
        sources.resolve("trial_T0000_no_such", "valid_seen")


def test_page_holds_every_question_and_is_deterministic(kitchen, tmp_path):
    text, files, entry = render(kitchen)
    assert render(kitchen) == (text, files, entry)  # same input, same bytes
    rows = _parse(text).rows
    expected = _release_rows(KITCHEN)
    assert len(expected) > 50 and set(rows) == {q["question_id"] for q in expected}
    for q in expected:
        shown = q["answer"] if q["qtype"] in ("short_summary", "long_summary") else q["question"]
        assert shown in rows[q["question_id"]], q["question_id"]
    assert entry["questions"] == len(expected) and entry["rule"] == "near_objects"  # a calibrated replay
    # every type with rows has its table, the extended config's after the nine (registry order)
    shown = re.findall(r'data-qtype="(\w+)"', text)
    assert set(shown) == {q["qtype"] for q in expected} - {"short_summary", "long_summary"}
    for name in ("map.png", "fidelity.png"):
        assert Image.open(io.BytesIO(files[name])).format == "PNG"
        assert b"tIME" not in files[name] and b"Software" not in files[name]


def test_conflicts_count_questions_against_the_replay(kitchen):
    """The release asks positives only about seen types and negatives only where the replay allows:
    none of its object questions contradicts the replay; a flipped answer does."""
    assert render(kitchen)[2]["conflicts"] == 0
    qs = [dict(q) for q in kitchen.questions]
    flip = next(q for q in qs if q["qtype"] == "object_yes_no" and q["answer"] == "yes")
    flip["answer"] = "no"  # a seen type asked as absent
    text, _, entry = render(dataclasses.replace(kitchen, questions=qs))
    assert entry["conflicts"] == 1 and text.count("against the replay</b>") == 1


def test_v1_replay_rule_only_seen_or_uncertain(kitchen):
    # a replay of model version 1 had no near_objects (nor target_bbox) column
    old = [{k: v for k, v in s.items() if k not in ("near_objects", "target_bbox")} for s in kitchen.states]
    kitchen = dataclasses.replace(kitchen, states=old)
    objs, types, rule = scene_objects(kitchen)
    assert rule == RULE_NONE
    seen_ids = {i for s in kitchen.states for i in s["visible_object_ids"]}
    assert {o["status"] for o in objs} == {"seen", "uncertain"}
    for o in objs:
        assert (o["status"] == "seen") == (
            o["id"] in seen_ids or any(i.startswith(o["id"] + "|") for i in seen_ids)
        ), o["id"]
    seen_types = {t for s in kitchen.states for t in s["visible_types"]}
    assert {t for t, st in types.items() if st == "seen"} == seen_types
    assert set(kitchen.inventory) <= set(types)


def test_near_objects_rule_splits_unseen_and_target_boxes_are_scored(kitchen):
    objs, _, _ = scene_objects(kitchen)
    unseen = sorted(o["id"] for o in objs if o["status"] != "seen")
    came_near = unseen[::2]  # every other unseen object came within the widened rule once
    states = [
        dict(
            s,
            near_objects=list(s["visible_object_ids"]) + (came_near if k == 3 else []),
            target_bbox=[10.0, 20.0, 110.0, 220.0] if s["target_u"] is not None else None,
        )
        for k, s in enumerate(kitchen.states)
    ]
    v2 = dataclasses.replace(kitchen, states=states)
    objs2, types2, rule = scene_objects(v2)
    assert rule == RULE_NEAR
    status = {o["id"]: o["status"] for o in objs2}
    assert all(status[i] == "uncertain" for i in came_near)
    assert all(status[i] == "unseen" for i in set(unseen) - set(came_near))
    for t, st in types2.items():
        drawn = {status[o["id"]] for o in objs2 if o["type"] == t}
        if st == "unseen":  # a type is surely unseen only when every placed instance is
            assert drawn == {"unseen"}
        if drawn == {"unseen"}:
            assert st == "unseen"
    text, _, entry = render(v2)
    assert entry["rule"] == "near_objects" and entry["unseen"] > 0
    assert "IoU" in text and RULE_NEAR in text.replace("&#x27;", "'")


def test_sample_spreads_over_room_types_and_is_seeded(sources):
    picked = show.sample_episodes(sources, 8, seed=0)
    assert len(picked) == len(set(picked)) == 8 and {s for s, _ in picked} == {"valid_seen"}
    scenes = dict(
        zip(
            *(sources.index("valid_seen").column(c).to_pylist() for c in ("episode_id", "scene")), strict=True
        )
    )
    rooms = [show.room_of(scenes[e]) for _, e in picked]
    assert sorted(set(rooms)) == ["bathroom", "bedroom", "kitchen", "living room"]
    assert all(rooms.count(r) == 2 for r in set(rooms))
    assert show.sample_episodes(sources, 8, seed=0) == picked
    assert show.sample_episodes(sources, 8, seed=1) != picked


def test_cli_sample_writes_index_and_pages(replay_dir, alfred, tmp_path):
    r = CliRunner().invoke(
        app,
        [
            "show",
            "--sample",
            "3",
            "--release",
            str(RELEASE),
            "--replay",
            str(replay_dir),
            "--out",
            str(tmp_path / "s"),
            "--alfred",
            str(alfred.path),
            "--no-progress",
        ],
    )
    assert r.exit_code == 0, r.output
    links = re.findall(r'href="([^"]+/index\.html)"', (tmp_path / "s" / "index.html").read_text())
    assert len(links) == 3 and all((tmp_path / "s" / link).is_file() for link in links)


def test_cli_errors(replay_dir, tmp_path):
    base = ["--release", str(RELEASE), "--replay", str(replay_dir), "--out", str(tmp_path)]
    r = CliRunner().invoke(app, ["show", *base])
    assert r.exit_code == 2 and "either an EPISODE or --sample" in r.output
    r = CliRunner().invoke(app, ["show", "trial_T0000_no_such", *base, "--split", "valid_seen"])
    assert r.exit_code == 1 and "not among the replayed episodes of valid_seen" in r.output
    r = CliRunner().invoke(app, ["show", KITCHEN, *base, "--split", "train"])
    assert r.exit_code == 1 and "episodes/train.parquet is missing" in r.output


def test_page_in_headless_chromium(kitchen, tmp_path):
    if show.find_browser() is None:
        pytest.skip("no Chromium on PATH (Debian: apt-get install -y chromium; .ci/run installs it)")
    page = tmp_path / KITCHEN / "index.html"
    show.write_page(kitchen, tmp_path)
    width = Image.open(page.parent / "map.png").size[0]

    dom = show.dump_dom(page)
    assert f'data-map="loaded:{width}"' in dom  # the map image loaded, at its own width
    rows = _parse(dom).rows
    expected = _release_rows(KITCHEN)
    assert set(rows) == {q["question_id"] for q in expected}
    for q in expected:
        shown = q["answer"] if q["qtype"] in ("short_summary", "long_summary") else q["question"]
        assert shown in rows[q["question_id"]], q["question_id"]

    # move the slider (the #step hook sets it and fires "input", as a drag does) to a state that sees
    # other types than state 0: the visible list must follow
    types = [sorted(s["visible_types"]) for s in kitchen.states]
    k = next(k for k, t in enumerate(types) if t and t != types[0])
    before, after = _parse(dom).chips, _parse(show.dump_dom(page, f"#step={k}")).chips
    assert before != after
    assert sorted({c.split(" ×")[0].removesuffix(" (no position)") for c in after}) == types[k]

    png = show.screenshot(page, tmp_path / "shot.png", size=(1200, 900), fragment=f"#step={k}")
    im = Image.open(png).convert("RGB")
    assert im.size == (1200, 900)
    assert max(ImageStat.Stat(im).stddev) > 20 and len(im.getcolors(1 << 20) or ()) > 200  # not blank


def test_v2_state_columns_are_read_from_the_replay(replay_dir, alfred, tmp_path):
    """A replay whose states carry near_objects and target_bbox (v2's) gives the near_objects rule."""
    import shutil

    import pyarrow as pa

    from qagen.corpus.visibility import states_path

    v2 = tmp_path / "replay"
    shutil.copytree(replay_dir, v2)
    t = pq.read_table(states_path(v2, "valid_seen"))
    near = pa.array(t.column("visible_object_ids").to_pylist(), pa.list_(pa.string()))
    boxes = pa.array(
        [[0.0, 0.0, 150.0, 150.0] if u is not None else None for u in t.column("target_u").to_pylist()],
        pa.list_(pa.float64()),
    )
    pq.write_table(
        t.append_column("near_objects", near).append_column("target_bbox", boxes),
        states_path(v2, "valid_seen"),
    )
    inp = show.Sources(RELEASE, v2, alfred.path).load("valid_seen", [KITCHEN])[KITCHEN]
    objs, _, rule = scene_objects(inp)
    assert rule == RULE_NEAR
    # near_objects == visible here: everything not seen is surely unseen
    assert {o["status"] for o in objs} == {"seen", "unseen"}
    text, _, _ = render(inp)
    assert text.count("IoU ") == sum(la.object_id is not None for la in inp.episode.low_actions)


def test_types_registered_at_run_time_get_their_tables_in_registry_order():
    """A page groups rows by the qtype registry, not the shipped tuples: the extended config's
    types (registered while its folder is read) follow the nine in their order; a type with no
    record at all is still shown, after them."""
    from qagen.corpus.extended import NAMES, known
    from qagen.show.fragments import question_groups

    def row(qtype: str, k: int) -> dict:
        return {"question_id": f"e/{qtype}/{k:02d}", "qtype": qtype, "question": f"q {qtype}?",
                "answer": "yes", "choices": [], "objects": [], "high_idx": -1, "annotation_idx": -1}

    rows = [row(q, 0) for q in ("zz_unregistered", *reversed(NAMES), "object_yes_no", "long_summary")]
    with known():
        html = question_groups(rows, {}, {}, {})
    shown = re.findall(r'data-qtype="(\w+)"', html)
    assert shown == ["object_yes_no", *NAMES, "zz_unregistered"]  # summaries are shown apart
    assert all(f"q {q}?" in html for q in NAMES)
