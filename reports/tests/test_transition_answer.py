"""The transitions result a user can act on (reports/transition_answer.py) on hand-made summaries: the
(1+E) tolerance from a ladder, the characters each method keeps up with from a load sweep, the
sentences, and the report's transitions section opening with them."""
import json

from reports import transition_answer as ta


def _doc(seed, methods, fails, handoff="in-loop", characters=1, latency=None, n=300):
    """A summary of `n` scenarios of `seed`: method m fails scenario i when i < fails[m] (a count)."""
    scen = []
    for i in range(n):
        for m in methods:
            scen.append({"scenario_id": f"s{seed}-{i:03d}_walk", "method": m, "success": not i < fails[m]})
    return {"config": {"seed": seed, "methods": methods, "handoff": handoff, "characters": characters,
                       "frame_budget_us": 1000.0, "latency_us": latency or {m: 10.0 for m in methods}},
            "scenarios": scen}


LADDER = ["brute", "ratio(eps=0.1)", "ratio(eps=0.5)", "ratio(eps=1)"]


def _ladder(seed):
    # brute fails 90 of 300; E = 0.1 the same scenarios; E = 0.5 fifteen more (5 points); E = 1 sixty more.
    return _doc(seed, LADDER, {"brute": 90, "ratio(eps=0.1)": 90, "ratio(eps=0.5)": 105, "ratio(eps=1)": 150},
                latency={m: 0 for m in LADDER})


def test_tolerance_is_the_largest_eps_within_two_points():
    tol = ta.tolerance([_ladder(1000), _ladder(1001)])
    assert [r["eps"] for r in tol["per_eps"]] == [0.1, 0.5, 1.0]
    assert tol["largest_eps"] == 0.1
    first, second, third = tol["per_eps"]
    assert first["mean"] == first["lo"] == first["hi"] == 0.0
    assert abs(second["mean"] - 0.05) < 1e-12 and second["lo"] > 0.02     # 5 points: out
    assert abs(third["mean"] - 0.2) < 1e-12
    assert tol["monotone"] and tol["seeds"] == [1000, 1001] and tol["scenarios"] == 600


def test_no_tolerance_when_the_first_rung_already_fails():
    d = _doc(1000, ["brute", "ratio(eps=0.05)"], {"brute": 0, "ratio(eps=0.05)": 60})
    assert ta.tolerance([d])["largest_eps"] is None
    assert "Even answers within (1+0.05)" in ta.sentences(ta.tolerance([d]), None)[0]


def _load_docs():
    docs = []
    for seed in (1000, 1001):
        docs.append(_doc(seed, ["brute"], {"brute": 90}, latency={"brute": 0}))  # unlimited time
        for n, kd_fails, brute_fails in ((1, 90, 150), (16, 90, 160), (64, 140, 200), (256, 90, 250)):
            docs.append(_doc(seed, ["brute", "kdtree"], {"brute": brute_fails, "kdtree": kd_fails},
                             characters=n, latency={"brute": 60.0, "kdtree": 10.0}))
    return docs


def test_characters_is_the_largest_n_with_every_smaller_n_passing():
    ch = ta.characters(_load_docs())
    kd, br = ch["per_method"]["kdtree"], ch["per_method"]["brute"]
    assert [r["n_characters"] for r in kd["per_n"]] == [1, 16, 64, 256]
    assert kd["largest_n"] == 16           # 64 fails; 256 passing again does not count
    assert br["largest_n"] is None          # 20 points worse at N = 1
    assert abs(kd["per_n"][0]["success"] - 0.7) < 1e-12
    # Against its own N = 1: kdtree's 64 is 50 failures worse, so it keeps up to 16; brute's 16 is 10 worse
    # of 300 per seed (3.3 points, over the bound).
    assert kd["keeps_up_to_n"] == 16 and br["keeps_up_to_n"] == 1


def test_sentences_and_the_report_section_lead_with_them(tmp_path):
    docs = [_ladder(1000)] + _load_docs()
    ans = ta.answer(docs)
    text = " ".join(ans["sentences"])
    assert "Answers within (1+0.1) of the nearest frame transition as well as exact search" in text
    assert "kdtree with 16" in text and "brute with none" in text
    assert ta.answer([{"config": {"seed": 1}, "scenarios": []}]) is None
    # The command line writes the figures.
    for i, d in enumerate(docs):
        (tmp_path / f"r{i}").mkdir()
        (tmp_path / f"r{i}" / "summary.json").write_text(json.dumps(d))
    out = tmp_path / "answer.json"
    assert ta.main([str(tmp_path / f"r{i}") for i in range(len(docs))] + ["--out", str(out)]) == 0
    assert json.loads(out.read_text())["tolerance"]["largest_eps"] == 0.1


def test_the_reports_transitions_section_opens_with_the_sentences(tmp_path):
    from reports.build import build_report
    roots = []
    for i, d in enumerate([_ladder(1000)] + _load_docs()):
        root = tmp_path / f"r{i}" / "transitions"
        root.mkdir(parents=True)
        (root / "summary.json").write_text(json.dumps({"schema_version": 2, "kind": "transitions", "methods": {}, **d}))
        roots.append(str(tmp_path / f"r{i}"))
    result = build_report(roots, str(tmp_path / "out"), log=lambda *a: None)
    section = next(s for s in result["doc"]["sections"] if s["id"] == "transitions")
    first = section["blocks"][0]
    assert first["type"] == "sentence" and first["text"].startswith("Answers within (1+0.1)")
    assert "kdtree with 16" in section["blocks"][1]["text"]
    # ... and so does the first screen, above the answer tables' sections.
    assert any("Answers within (1+0.1)" in t for t in result["doc"]["sections"][0].get("sentences", []) or
               [b.get("text", "") for b in result["doc"]["sections"][0]["blocks"]])


def test_the_transitions_table_says_how_the_hand_off_was_decided():
    from reports import tables
    doc = {"config": {"handoff": "in-loop", "characters": 64, "frame_budget_us": 1000.0, "latency_us": {"kdtree": 10.0}},
           "methods": {"kdtree": {"kinds": {"all": {"n": 3, "success_rate": 0.5, "handoff_delay_frames_mean": 1.0}}}}}
    t = tables.transitions_table(doc)
    assert "handoff_delay_frames_mean" in t["headers"] and "Hand-off in the loop" in t["caption"]
    assert "64 character(s)" in t["caption"] and "kdtree 10 µs" in t["caption"]
    doc["config"]["handoff"] = "shared"
    t = tables.transitions_table(doc)
    assert "Hand-off shared" in t["caption"]
