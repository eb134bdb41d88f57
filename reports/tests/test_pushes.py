"""The push benchmark's section (reports/fig_pushes.py, build._pushes_section) on the fixture's hand-made
pushes.json: forward holds up to 20 N·s with stepping and 10 without, left 30 and 20; walks pushed at
20 N·s hold 8 of 12 with stepping and 7 of 12 without, none at 40; unpushed walks 23 of 24 with the root
assistance and 1 of 24 without it."""
import copy
import json
import shutil

import pytest

from reports import fig_pushes
from reports.build import build_report
from reports.load import SchemaError, load_results


@pytest.fixture
def doc(fixture_dir):
    with open(f"{fixture_dir}/pushes/pushes.json") as f:
        return json.load(f)


def test_the_loader_reads_pushes_json_from_the_pushes_folder(fixture_dir):
    res = load_results(fixture_dir)
    assert res.pushes is not None and res.pushes_file.endswith("pushes/pushes.json")
    assert len(res.pushes["standing"]) == 6 and len(res.pushes["walking_baseline"]) == 2


def test_a_pushes_json_of_another_schema_is_refused_by_name(fixture_copy):
    p = fixture_copy / "pushes" / "pushes.json"
    d = json.loads(p.read_text())
    d["schema_version"] = 7
    p.write_text(json.dumps(d))
    with pytest.raises(SchemaError, match="pushes.json: unknown schema_version 7"):
        load_results(str(fixture_copy))


def test_sentences_give_the_limits_the_walks_and_the_unpushed_walks(doc):
    said = fig_pushes.sentences(doc)
    assert said[0] == ("Standing, stepping holds chest pushes up to (without stepping, in brackets; every magnitude up "
                       "to it held in at least 9 of 10 starts): forward 20 N·s (10 N·s); left 30 N·s (20 N·s).")
    assert said[1] == "Pushed walks held, over every direction and gait phase: 20 N·s 8 of 12 (7 without stepping); none at 40 N·s."
    assert said[2].startswith("Unpushed, the walks held 23 of 24 impact times with the root assistance and 1 of 24 "
                              "without it: the walking ragdoll does not walk on its own.")


def test_walks_held_at_no_magnitude_say_so_from_the_first_one(doc):
    d = copy.deepcopy(doc)
    d["walking"] = [dict(r, magnitude_ns=m) for m in (10, 20, 30) for r in doc["walking"][2:3]]
    assert fig_pushes.sentences(d)[1] == "Pushed walks held, over every direction and gait phase: none at 10 N·s or more."


def test_a_walker_that_holds_without_assistance_is_not_called_dependent_on_it(doc):
    d = copy.deepcopy(doc)
    for row in d["walking_baseline"]:
        row["unassisted"]["held"] = 12
    said = fig_pushes.sentences(d)
    assert said[2] == "Unpushed, the walks held 23 of 24 impact times with the root assistance and 24 of 24 without it."


def test_a_file_without_the_baseline_has_no_baseline_sentence_or_table(doc):
    d = copy.deepcopy(doc)
    del d["walking_baseline"]
    d["walking_baseline"] = []
    assert len(fig_pushes.sentences(d)) == 2
    assert fig_pushes.baseline_table(d) is None
    assert fig_pushes.baseline_totals(d) is None


def test_tables_hold_the_hand_known_cells(doc):
    lim = fig_pushes.limits_table(doc)
    assert lim["rows"] == [["forward", "20 N·s", "10 N·s"], ["left", "30 N·s", "20 N·s"]]
    walk = fig_pushes.walking_table(doc)
    assert walk["headers"] == ["push (N·s)", "double support", "late single support"]
    assert walk["rows"] == [["20", "5/8 · 4/8", "3/4 · 3/4"], ["40", "0/8 · 0/8", "0/4 · 0/4"]]
    base = fig_pushes.baseline_table(doc)
    assert base["rows"] == [["humanoid3d_walk.txt", "12/12", "1/12"], ["humanoid3d_stealthy_walk.txt", "11/12", "0/12"]]


def test_provenance_names_the_settings_the_database_checksum_and_the_build(doc):
    text = fig_pushes.provenance(doc, "R/pushes/pushes.json")
    assert text == ("From R/pushes/pushes.json; perturbation seed 2026, 10 starts per standing push, 2 s simulated after "
                    "each push, external forces capped at 0.1 × body weight; database deepmimic (11432 rows, features "
                    "sha256 ffffffffffff…); built from commit 0123456789ab, GNU 14.2.0, Release, on Fixture CPU 2.0GHz "
                    "(made-up test data).")
    d = copy.deepcopy(doc)
    del d["dataset"]
    d["environment"]["git_dirty"] = True
    text = fig_pushes.provenance(d, "P")
    assert "database /cache/db/deepmimic-300ffa183f4c3a60 (no checksum recorded)" in text
    assert "0123456789ab with local changes" in text


def test_the_figure_draws_exactly_the_shares(doc, tmp_path):
    fig = fig_pushes.pushes_figure(doc, str(tmp_path))
    assert (tmp_path / fig["file"]).stat().st_size > 0
    s = fig["series"]
    assert s["standing"]["forward stepping"] == {"magnitude_ns": [10.0, 20.0, 30.0], "held_share": [1.0, 0.9, 0.4]}
    assert s["standing"]["left no stepping"]["held_share"] == [1.0, 0.9, 0.2]
    assert s["walking"]["stepping"] == {"magnitude_ns": [20.0, 40.0], "held_share": [8 / 12, 0.0]}
    assert s["baseline"] == {"assisted": 23 / 24, "unassisted": 1 / 24}


def test_the_report_has_the_section_and_without_pushes_names_make_pushes(fixture_copy, tmp_path):
    result = build_report(str(fixture_copy), str(tmp_path / "with"), log=lambda *a: None)
    sec = next(s for s in result["doc"]["sections"] if s["id"] == "pushes")
    assert [b["type"] for b in sec["blocks"]] == ["sentence"] * 3 + ["figure", "table", "text", "table", "table"]
    shutil.rmtree(fixture_copy / "pushes")
    result = build_report(str(fixture_copy), str(tmp_path / "without"), log=lambda *a: None)
    assert not any(s["id"] == "pushes" for s in result["doc"]["sections"])
    gone = next(c for c in result["collapsed"] if c["id"] == "pushes")
    assert gone["run"] == "make pushes" and "pushes/pushes.json" in gone["notes"][0]


def test_pushes_come_from_whichever_folder_has_them(fixture_copy, tmp_path):
    from reports.load import load_many
    alone = tmp_path / "pushes-only"
    shutil.move(str(fixture_copy / "pushes"), str(alone))
    res = load_many([str(fixture_copy), str(alone)])
    assert res.pushes is not None and res.pushes_file == str(alone / "pushes.json")
    assert not any(m.startswith("pushes") for m in res.missing)


def test_an_unreadable_pushes_json_is_skipped_by_name_and_the_section_says_so(fixture_copy, tmp_path):
    p = fixture_copy / "pushes" / "pushes.json"
    p.write_text('{"schema_version": 1, "kind": "pus')   # truncated
    res = load_results(str(fixture_copy))
    assert res.pushes is None
    assert any(s.startswith(str(p)) and "not readable JSON" in s for s in res.skipped), res.skipped
    result = build_report(str(fixture_copy), str(tmp_path / "out"), log=lambda *a: None)
    gone = next(c for c in result["collapsed"] if c["id"] == "pushes")
    assert gone["notes"] == ["not run: pushes (pushes.json unreadable; see skipped input)"]
