"""The scaling figure's row labels and exact-method exponents (issue 14): hand-written scaling records whose
sizes say how their rows were made; the series must carry one label per size (the records' `rows_made`),
the exact methods' latency exponents (figure keys beside the series) (and not the approximate ones'), and the values fitted by hand:
brute latency 100, 1000 us at n = 1e4, 1e5 is slope 1; kdtree 10, 100*sqrt(10)/10 ... is slope 0.5."""

import math

from reports.fig_scaling import scaling_figures
from reports.plotting import Styles


def rec(method, n, latency, exact, made):
    return {"dataset": f"all@{n}", "scale_of": "all", "query_set": "heldout", "k": 10, "method": method,
            "library": "posebench", "build_params": {}, "query_params": {}, "status": "ok", "exact": exact,
            "n_base": float(n), "build_s": n / 1e5, "index_bytes": float(n * 100), "latency_us_mean": latency,
            "rows_made": made}


def test_rows_made_and_exact_exponents(tmp_path):
    made = {10000: "resampled, subset", 100000: "resampled, all rows", 200000: "resampled, all rows + mirrored"}
    recs = []
    for n, m in made.items():
        recs.append(rec("brute", n, n / 100.0, True, m))
        recs.append(rec("kdtree", n, 10.0 * math.sqrt(n / 10000), True, m))
        recs.append(rec("lsh", n, 5.0, False, m))
    figs = scaling_figures(recs, str(tmp_path), Styles(["brute", "kdtree", "lsh"]))
    assert len(figs) == 1
    s = figs[0]
    assert s["rows_made"] == {"10000": "resampled, subset", "100000": "resampled, all rows",
                              "200000": "resampled, all rows + mirrored"}
    ex = s["exact_latency_exponents"]
    assert sorted(ex) == ["brute", "kdtree"]
    assert math.isclose(ex["brute"], 1.0, rel_tol=1e-9)
    assert math.isclose(ex["kdtree"], 0.5, rel_tol=1e-9)
    assert "brute b=1.00" in figs[0]["caption"] and "kdtree b=0.50" in figs[0]["caption"]
    assert "lsh b=" not in figs[0]["caption"]
    assert (tmp_path / figs[0]["file"]).is_file()


def test_records_without_labels_draw_as_before(tmp_path):
    recs = [rec("brute", n, n / 100.0, True, None) for n in (10000, 100000)]
    for r in recs:
        del r["rows_made"]
    s = scaling_figures(recs, str(tmp_path), Styles(["brute"]))[0]
    assert s["rows_made"] == {}
    assert "Under each size" not in scaling_figures(recs, str(tmp_path), Styles(["brute"]))[0]["caption"]
