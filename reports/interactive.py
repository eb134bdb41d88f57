"""The interactive page, interactive.html: the report's search, transition and stream numbers as plotly charts
the reader can hover, re-axis and filter, written beside index.html (which keeps the static PNGs).

Offline by construction: plotly.js (from the pinned `plotly` Python package) is inlined once, the data of every
chart is an inline JSON block, and the page references no URL at all, so it works opened from file:// with no
network. The page's own script (PAGE_JS) turns each chart spec into plotly traces; the controls above a chart
pick the x and y fields, log or linear scales and (transitions) the scenario kind, and redraw with
Plotly.react keeping what the legend has hidden.

Chart spec (one JSON object per chart, built by the *_charts functions; the tests read these too):
  {"id", "title", "caption", "connect": "frontier" | "sorted" | "none",
   "x": [axis option], "y": [axis option], "subsets": [{"key", "label"}] (first is the default),
   "series": [{"name", "peer": bool, "color": "#rrggbb", "symbol": plotly symbol,
               "data": {subset key: {"text": [hover html per point], field: [value or null per point]}}}]}
  axis option = {"field", "label", "better": "low" | "high", "log": default log axis?}.
"frontier" draws every point and joins the series' Pareto frontier for the chosen axes (recomputed when the
axes change); "sorted" joins the points in their order; "none" draws markers only.

Looks: ours are filled markers with solid lines, peers open markers with dashed lines, listed in separate legend
groups. Colours and shapes are plotting.Styles' (the static figures use the same): a colour-blind-safe set of 12
paired with 7 marker shapes, ours ordered first.
"""

from __future__ import annotations

import html
import json
import math
import os
import statistics

from . import durable, metrics
from .fig_streams import PLOTLY_DASHES, source_dashes, stream_rows
from .load import method_list, score_label, transition_scores
from .load import _number
from .plotting import PALETTE, SHAPES, Styles, series_order, slug  # noqa: F401
from .writers import CSS

FILE = "interactive.html"

# One look per series for the static figures and this page (plotting.py).
Looks = Styles


def _val(v):
    """A finite float, or None (JSON null: plotly leaves a gap)."""
    x = _number(v)
    return x if math.isfinite(x) else None


def _fmt(v, unit=""):
    x = _number(v)
    if not math.isfinite(x):
        return "n/a"
    return f"{x:.4g}{unit}"


def _mib(v):
    x = _number(v)
    return f"{x / 2**20:.4g} MiB" if math.isfinite(x) else "n/a"


def _line(label, value):
    return f"{html.escape(label)}: <b>{html.escape(str(value))}</b>"


def _series(name, peer, looks, data):
    return {"name": str(name), "peer": bool(peer), "color": looks.color(name), "symbol": looks.symbol(name),
            "data": data}


# ---------------------------------------------------------------- accuracy (Pareto) charts

ACC_FIELDS = ("latency_us_mean", "latency_us_p50", "latency_us_p99", "qps", "recall_at_k", "recall_at_1",
              "mean_dist_ratio")


def _search_hover(r):
    q = metrics.param_text(r.get("query_params") or {}) or "none"
    b = metrics.param_text(r.get("build_params") or {}) or "none"
    lines = [f"<b>{html.escape(str(r.get('spec') or metrics.setting_label(r)))}</b>",
             _line("method", metrics.series_key(r) + (" (peer)" if metrics.is_peer(r) else "")),
             _line("build params", b), _line("query params", q),
             _line(f"recall@{metrics.k_text(r.get('k'))}", _fmt(r.get("recall_at_k"))),
             _line("recall@1", _fmt(r.get("recall_at_1"))),
             _line("distance ratio mean / max", f"{_fmt(r.get('mean_dist_ratio'))} / {_fmt(r.get('max_dist_ratio'))}"),
             _line("latency mean / p50 / p99", f"{_fmt(r.get('latency_us_mean'))} / {_fmt(r.get('latency_us_p50'))}"
                   f" / {_fmt(r.get('latency_us_p99'))} µs"),
             _line("QPS (1 thread)", _fmt(r.get("qps"))),
             _line("memory", _mib(r.get("index_bytes"))),
             _line("build time", _fmt(r.get("build_s"), " s"))]
    if metrics.finite(r.get("dist_evals_mean")):
        lines.append(_line("distance evaluations / query", _fmt(r.get("dist_evals_mean"))))
    return "<br>".join(lines)


def accuracy_charts(records, looks: Looks):
    """One chart per (dataset, query set, k) of ok, non-scaling search records."""
    plain = [r for r in records if not r.get("scale_of") and r.get("status", "ok") == "ok"]
    charts = []
    groups = metrics.group_by(plain, "dataset", "query_set", "k")
    for (dataset, query_set, k), recs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        kt = metrics.k_text(k)
        series = []
        by = metrics.by_series(recs)
        for key in sorted(by, key=lambda s: (metrics.is_peer(by[s][0]), s)):
            mrecs = by[key]
            d = {f: [_val(r.get(f)) for r in mrecs] for f in ACC_FIELDS}
            d["text"] = [_search_hover(r) for r in mrecs]
            series.append(_series(key, metrics.is_peer(mrecs[0]), looks, {"all": d}))
        charts.append({
            "id": f"accuracy-{slug(dataset, query_set, 'k' + kt)}",
            "title": f"Accuracy vs speed — {dataset}, {query_set} queries, k = {kt}",
            "caption": (f"Every point is one setting (build × query parameters; {len(recs)} runs); each line joins "
                        "a method's Pareto frontier for the axes shown. Hover a point for its numbers."),
            "connect": "frontier",
            "x": [{"field": "latency_us_mean", "label": "single-query latency, mean (µs)", "better": "low", "log": True},
                  {"field": "latency_us_p50", "label": "single-query latency, p50 (µs)", "better": "low", "log": True},
                  {"field": "latency_us_p99", "label": "single-query latency, p99 (µs)", "better": "low", "log": True},
                  {"field": "qps", "label": "queries per second (1 thread)", "better": "high", "log": True}],
            "y": [{"field": "recall_at_k", "label": f"recall@{kt}", "better": "high", "log": False},
                  {"field": "mean_dist_ratio", "label": "mean distance ratio (returned / true)", "better": "low",
                   "log": False},
                  {"field": "recall_at_1", "label": "recall@1", "better": "high", "log": False}],
            "subsets": [{"key": "all", "label": "all"}],
            "series": series})
    return charts


# ---------------------------------------------------------------- transitions

TRANS_RATES = (("success_rate", "success rate", "high"), ("fell_rate", "fell rate", "low"),
               ("rest_detected_rate", "rest detected rate", "high"))


def _score_fields(summary):
    """[(field, label, better)] of the summary's score table ("low" / "high", as the charts spell it)."""
    return [(s["name"], score_label(s), "high" if s["better"] == "higher" else "low") for s in transition_scores(summary)]


def _transition_hover(name, row, m, scores):
    lines = [f"<b>{html.escape(name)}</b>", _line("exact search", {True: "yes", False: "no"}.get(m.get("exact"), "n/a")),
             _line("scenarios", _fmt(row.get("n"))),
             _line("search latency, mean", _fmt(row.get("search_latency_us_mean"), " µs")),
             _line("build time", _fmt(m.get("build_s"), " s"))]
    lines += [_line(label, _fmt(row.get(f))) for f, label, _ in TRANS_RATES]
    lines += [_line(label + ", mean", _fmt(row.get(f + "_mean"))) for f, label, _ in scores]
    return "<br>".join(lines)


def transition_charts(summary, looks: Looks, peer_methods=frozenset()):
    """One chart: a point per method spec, x = mean search latency, y = a chosen score, per scenario kind."""
    ms = method_list(summary)
    if not ms:
        return []
    kinds = sorted({k for m in ms for k in (m.get("by_kind") or {})})
    subsets = [{"key": "all", "label": "all kinds"}] + [{"key": k, "label": k} for k in kinds]
    y_opts = [{"field": f, "label": label, "better": b, "log": False} for f, label, b in TRANS_RATES]
    scores = _score_fields(summary)
    y_opts += [{"field": f + "_mean", "label": label + ", mean", "better": b, "log": False} for f, label, b in scores]
    series = []
    for m in sorted(ms, key=lambda m: str(m["method"])):
        name = str(m["method"])
        data = {}
        for sub in subsets:
            row = m if sub["key"] == "all" else (m.get("by_kind") or {}).get(sub["key"])
            if not row:
                continue
            d = {o["field"]: [_val(row.get(o["field"]))] for o in y_opts}
            d["search_latency_us_mean"] = [_val(row.get("search_latency_us_mean", m.get("latency_us_mean")))]
            d["build_s"] = [_val(m.get("build_s"))]
            d["text"] = [_transition_hover(name, row, m, scores)]
            data[sub["key"]] = d
        series.append(_series(name, name.split("(", 1)[0] in peer_methods, looks, data))
    n_scen = len(summary.get("scenarios") or [])
    return [{
        "id": "transitions-scores",
        "title": "Transition scores vs search latency",
        "caption": (f"One point per method: its mean over the scenarios ({n_scen} scenario records) of the kind "
                    "chosen. Lower residual, jump, skate and jerk are better; a fast method that lowers the "
                    "success rate is not a free win."),
        "connect": "none",
        "x": [{"field": "search_latency_us_mean", "label": "search latency, mean (µs)", "better": "low", "log": True},
              {"field": "build_s", "label": "build time (s)", "better": "low", "log": True}],
        "y": y_opts, "subsets": subsets, "series": series}]


SCENARIO_FIELDS = ("latency_us", "match_dist", "match_ratio")


def _scenario_hover(sc, scores):
    ok = sc.get("success")
    lines = [f"<b>{html.escape(str(sc.get('method')))}</b> — {html.escape(str(sc.get('scenario_id')))}",
             _line("kind", sc.get("kind", "n/a")), _line("clip", sc.get("clip", "n/a")),
             _line("impact", f"{sc.get('impact_body', 'n/a')}, {_fmt(sc.get('magnitude_ns'), ' N·s')} at "
                   f"{_fmt(sc.get('direction_deg'), '°')}"),
             _line("outcome", ("success" if ok else "failed" if ok is False else "n/a") +
                   (", fell" if sc.get("fell") else "")),
             _line("matched", f"{sc.get('matched_clip', 'n/a')} frame {sc.get('matched_frame', 'n/a')} "
                   f"(distance {_fmt(sc.get('match_dist'))}, ratio to exact {_fmt(sc.get('match_ratio'))})"),
             _line("search latency", _fmt(sc.get("latency_us"), " µs"))]
    if sc.get("failure_reason"):
        lines.append(_line("failure", sc["failure_reason"]))
    lines += [_line(label, _fmt(sc.get(f))) for f, label, _ in scores]
    return "<br>".join(lines)


def scenario_charts(summary, looks: Looks, peer_methods=frozenset()):
    """One chart: a point per (method, scenario), so a reader can find the scenario behind an outlier."""
    scen = [sc for sc in (summary or {}).get("scenarios") or [] if isinstance(sc, dict) and sc.get("method")]
    if not scen:
        return []
    kinds = sorted({str(sc["kind"]) for sc in scen if sc.get("kind")})
    subsets = [{"key": "all", "label": "all kinds"}] + [{"key": k, "label": k} for k in kinds]
    scores = _score_fields(summary)
    fields = SCENARIO_FIELDS + tuple(f for f, _, _ in scores)
    series = []
    for name in sorted({str(sc["method"]) for sc in scen}):
        mine = [sc for sc in scen if str(sc["method"]) == name]
        data = {}
        for sub in subsets:
            rows = [sc for sc in mine if sub["key"] == "all" or str(sc.get("kind")) == sub["key"]]
            if rows:
                data[sub["key"]] = {f: [_val(sc.get(f)) for sc in rows] for f in fields}
                data[sub["key"]]["text"] = [_scenario_hover(sc, scores) for sc in rows]
        series.append(_series(name, name.split("(", 1)[0] in peer_methods, looks, data))
    return [{
        "id": "transitions-scenarios",
        "title": "Transition scores per scenario",
        "caption": (f"One point per (method, scenario): {len(scen)} scenario records. Hover an outlier for its "
                    "scenario, clip, impact, matched frame and failure reason."),
        "connect": "none",
        "x": [{"field": "latency_us", "label": "search latency (µs)", "better": "low", "log": True},
              {"field": "match_ratio", "label": "match distance ÷ exact match distance", "better": "low",
               "log": False},
              {"field": "match_dist", "label": "match distance", "better": "low", "log": False}],
        "y": [{"field": f, "label": label, "better": b, "log": False} for f, label, b in scores],
        "subsets": subsets, "series": series}]


# ---------------------------------------------------------------- scaling

SCALE_FIELDS = ("latency_us_mean", "latency_us_p99", "build_s", "index_bytes", "recall_at_k")


def _scale_hover(label, n, recs, med):
    lines = [f"<b>{html.escape(label)}</b>", _line("database size n", f"{int(n):,}"),
             _line("latency mean / p99", f"{_fmt(med['latency_us_mean'])} / {_fmt(med['latency_us_p99'])} µs"),
             _line("recall@k", _fmt(med["recall_at_k"])), _line("memory", _mib(med["index_bytes"])),
             _line("build time", _fmt(med["build_s"], " s"))]
    if len(recs) > 1:
        lines.append(_line("records (medians shown)", len(recs)))
    return "<br>".join(lines)


def scaling_charts(records, looks: Looks):
    """One chart per (base dataset, query set, k) of the scaling runs: a line per setting over n."""
    scaled = [r for r in records if r.get("scale_of") and r.get("status", "ok") == "ok"
              and metrics.finite(r.get("n_base"))]
    charts = []
    for (base, qs, k), recs in sorted(metrics.group_by(scaled, "scale_of", "query_set", "k").items(),
                                      key=lambda kv: tuple(map(str, kv[0]))):
        per = {}
        for r in recs:
            per.setdefault(metrics.setting_label(r), {}).setdefault(r["n_base"], []).append(r)
        series = []
        for label, by_n in sorted(per.items(), key=lambda kv: (metrics.is_peer(next(iter(kv[1].values()))[0]),
                                                               kv[0])):
            first = next(iter(by_n.values()))[0]
            d = _median_columns(by_n, "n_base", SCALE_FIELDS, lambda n, recs, med: _scale_hover(label, n, recs, med))
            s = _series(label, metrics.is_peer(first), looks, {"all": d})
            s["color"], s["symbol"] = looks.color(metrics.series_key(first)), looks.symbol(metrics.series_key(first))
            series.append(s)
        kt = metrics.k_text(k)
        charts.append({
            "id": f"scaling-{slug(base, qs, 'k' + kt)}",
            "title": f"Scaling — {base}, {qs} queries, k = {kt}",
            "caption": ("A line per setting over database sizes (subsets of the dataset); repeated runs at one size "
                        "are reduced to their median."),
            "connect": "sorted",
            "x": [{"field": "n_base", "label": "database size n (frames)", "better": "low", "log": True}],
            "y": [{"field": "latency_us_mean", "label": "latency, mean (µs)", "better": "low", "log": True},
                  {"field": "latency_us_p99", "label": "latency, p99 (µs)", "better": "low", "log": True},
                  {"field": "build_s", "label": "build time (s)", "better": "low", "log": True},
                  {"field": "index_bytes", "label": "index memory (bytes)", "better": "low", "log": True},
                  {"field": "recall_at_k", "label": f"recall@{kt}", "better": "high", "log": False}],
            "subsets": [{"key": "all", "label": "all"}],
            "series": series})
    return charts


# ---------------------------------------------------------------- streams

STREAM_FIELDS = ("speedup_vs_cold", "warm_fraction", "latency_us_mean", "latency_us_p50", "latency_us_p99",
                 "cold_latency_us_mean", "dist_evals_mean")


def _median(recs, field):
    xs = [_number(r.get(field)) for r in recs]
    xs = [x for x in xs if math.isfinite(x)]
    return statistics.median(xs) if xs else None



def _median_columns(groups, x_name, fields, hover):
    """One chart series from records grouped by an x value ({x: [record, ...]}): the sorted x values as
    `x_name`, per field the median over each group, and a hover text per point (hover(x, records, medians))."""
    xs = sorted(groups)
    d = {f: [] for f in fields}
    d[x_name], d["text"] = [float(x) for x in xs], []
    for x in xs:
        med = {f: _median(groups[x], f) for f in fields}
        for f in fields:
            d[f].append(med[f])
        d["text"].append(hover(x, groups[x], med))
    return d

def _stream_hover(name, rate, recs, med):
    r = recs[0]
    ident = all(x.get("identical_to_cold") is True for x in recs)
    lines = [f"<b>{html.escape(str(r.get('spec') or name))}</b>", _line("source", name.rsplit(" / ", 1)[-1]),
             _line("query set", r.get("query_set")), _line("frame rate", _fmt(rate, " Hz")),
             _line("speed-up over cold kdtree", _fmt(med["speedup_vs_cold"], "×")),
             _line("answered from the warm state", _fmt(med["warm_fraction"])),
             _line("latency mean / p50 / p99", f"{_fmt(med['latency_us_mean'])} / {_fmt(med['latency_us_p50'])} / "
                   f"{_fmt(med['latency_us_p99'])} µs"),
             _line("cold kdtree latency, mean", _fmt(med["cold_latency_us_mean"], " µs")),
             _line("answers identical to cold", "yes" if ident else "NO"),
             _line("memory", _mib(r.get("index_bytes"))), _line("build time", _fmt(r.get("build_s"), " s")),
             _line("streams × queries", f"{_fmt(r.get('n_streams'))} × {_fmt(r.get('n_query'))}")]
    if len(recs) > 1:
        lines.append(_line("records (medians shown)", len(recs)))
    return "<br>".join(lines)


def stream_charts(records, looks: Looks):
    """One chart per (dataset, k): a line per (method setting, stream source) over the frame rates."""
    groups = {}
    for ds, k, label, src, rate, r in stream_rows(records):
        if rate is not None:
            groups.setdefault((ds, k), {}).setdefault((label, src), {}).setdefault(rate, []).append(r)
    charts = []
    for (ds, k), lines in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        series = []
        dashes = source_dashes((src for (_, src) in lines), PLOTLY_DASHES)
        for (label, src), by_rate in sorted(lines.items(), key=lambda kv: (metrics.is_peer(
                next(iter(kv[1].values()))[0]), kv[0])):
            rates = sorted(by_rate)
            first = by_rate[rates[0]][0]
            name = f"{label} / {src}"
            d = _median_columns(by_rate, "rate_hz", STREAM_FIELDS,
                                lambda rate, recs, med: _stream_hover(name, rate, recs, med))
            s = _series(name, metrics.is_peer(first), looks, {"all": d})
            s["color"], s["symbol"] = looks.color(metrics.series_key(first)), looks.symbol(metrics.series_key(first))
            s["dash"] = dashes[src]
            series.append(s)
        kt = metrics.k_text(k)
        charts.append({
            "id": f"streams-{slug(ds, 'k' + kt)}",
            "title": f"Streams — {ds}, k = {kt}",
            "caption": ("Warm-started exact search along query streams against cold kdtree on the same queries in "
                        "the same run (speed-up 1 = no gain); solid: held-out clips, each other source its own dash. "
                        "Repeated records at one rate are reduced to their median."),
            "connect": "sorted",
            "x": [{"field": "rate_hz", "label": "stream frame rate (Hz)", "better": "high", "log": True}],
            "y": [{"field": "speedup_vs_cold", "label": "speed-up over cold kdtree", "better": "high", "log": True},
                  {"field": "warm_fraction", "label": "fraction answered from the warm state", "better": "high",
                   "log": False},
                  {"field": "latency_us_mean", "label": "latency, mean (µs)", "better": "low", "log": True},
                  {"field": "latency_us_p99", "label": "latency, p99 (µs)", "better": "low", "log": True},
                  {"field": "dist_evals_mean", "label": "distance evaluations / query", "better": "low", "log": True}],
            "subsets": [{"key": "all", "label": "all"}],
            "series": series})
    return charts


# ---------------------------------------------------------------- page

PAGE_CSS = """
.chart{margin:1em 0 2.5em}.controls{font-size:.85em;margin:.3em 0}.controls label{margin-right:1.2em}
.controls select{font-size:1em}.plot{width:100%;height:560px}
.legendkey{font-size:.85em;color:#555}
"""

# The page's own script: chart spec -> plotly traces, Pareto frontier, controls. Kept small and dependency-free.
PAGE_JS = r"""
(function(){
'use strict';
var CONFIG={displaylogo:false,responsive:true,modeBarButtonsToRemove:['sendDataToCloud']};
function better(a,b,dir){return dir==='high'?a>b:a<b;}
// Indices of the Pareto-optimal points: best x first; a point is kept when its y beats every point before it.
function pareto(xs,ys,xo,yo){
  var idx=[];for(var i=0;i<xs.length;i++){if(xs[i]!==null&&ys[i]!==null&&isFinite(xs[i])&&isFinite(ys[i]))idx.push(i);}
  var sx=xo.better==='high'?-1:1, sy=yo.better==='high'?-1:1;
  idx.sort(function(a,b){return (sx*xs[a]-sx*xs[b])||(sy*ys[a]-sy*ys[b]);});
  var out=[],best=null;
  idx.forEach(function(i){if(best===null||better(ys[i],best,yo.better)){out.push(i);best=ys[i];}});
  return out;
}
function pick(opts,field){for(var i=0;i<opts.length;i++){if(opts[i].field===field)return opts[i];}return opts[0];}
function traces(spec,st){
  var xo=pick(spec.x,st.x),yo=pick(spec.y,st.y);
  return spec.series.map(function(s){
    var d=s.data[st.subset]||{text:[]},xs=d[xo.field]||[],ys=d[yo.field]||[],text=d.text||[];
    var X=xs,Y=ys,T=text,mode='markers';
    if(spec.connect==='frontier'){
      // frontier points first (joined by the line), then every other point cut off by a null (a lone marker)
      var fr=pareto(xs,ys,xo,yo),on={};X=[];Y=[];T=[];
      fr.forEach(function(i){on[i]=1;X.push(xs[i]);Y.push(ys[i]);T.push(text[i]);});
      for(var i=0;i<xs.length;i++){if(!on[i]){X.push(null);Y.push(null);T.push(null);X.push(xs[i]);Y.push(ys[i]);T.push(text[i]);}}
      mode='lines+markers';
    }else if(spec.connect==='sorted'){mode='lines+markers';}
    return {type:'scatter',mode:mode,name:s.name,x:X,y:Y,text:T,connectgaps:false,
      hovertemplate:'%{text}<extra></extra>',
      legendgroup:s.peer?'peers':'ours',
      legendgrouptitle:{text:s.peer?'peers (open markers, dashed)':'ours (filled markers, solid)'},
      marker:{color:s.color,size:9,symbol:s.peer?s.symbol+'-open':s.symbol,line:{color:s.color,width:s.peer?2:0.5}},
      line:{color:s.color,width:2,dash:s.dash||(s.peer?'dash':'solid')}};
  });
}
function layout(spec,st){
  var xo=pick(spec.x,st.x),yo=pick(spec.y,st.y);
  return {margin:{t:30,r:10,b:60,l:70},hovermode:'closest',hoverlabel:{align:'left'},
    legend:{groupclick:'toggleitem',tracegroupgap:14,font:{size:11}},
    xaxis:{title:{text:xo.label+(st.xlog?' — log':'')},type:st.xlog?'log':'linear'},
    yaxis:{title:{text:yo.label+(st.ylog?' — log':'')},type:st.ylog?'log':'linear'}};
}
function draw(spec,gd,st){
  var old={};(gd.data||[]).forEach(function(t){old[t.name]=t.visible;});
  var T=traces(spec,st);T.forEach(function(t){if(old[t.name]!==undefined)t.visible=old[t.name];});
  return Plotly.react(gd,T,layout(spec,st),CONFIG);
}
function select(label,opts,cls,value){
  var l=document.createElement('label');l.textContent=label+' ';var s=document.createElement('select');s.className=cls;
  opts.forEach(function(o){var e=document.createElement('option');e.value=o[0];e.textContent=o[1];s.appendChild(e);});
  s.value=value;l.appendChild(s);return [l,s];
}
var charts={},pending=[];
document.querySelectorAll('script.chart-spec').forEach(function(el){
  var spec=JSON.parse(el.textContent),box=document.getElementById(spec.id),gd=box.querySelector('.plot');
  var st={x:spec.x[0].field,y:spec.y[0].field,subset:spec.subsets[0].key,xlog:spec.x[0].log,ylog:spec.y[0].log};
  var ctl=box.querySelector('.controls'),sel={};
  function add(key,label,opts,value){var p=select(label,opts,'ctl-'+key,value);ctl.appendChild(p[0]);sel[key]=p[1];}
  var xy=function(o){return [o.field,o.label];};
  if(spec.x.length>1)add('x','x axis',spec.x.map(xy),st.x);
  add('y','y axis',spec.y.map(xy),st.y);
  if(spec.subsets.length>1)add('subset','scenario kind',spec.subsets.map(function(s){return [s.key,s.label];}),st.subset);
  var sc=[['log','log'],['linear','linear']];
  add('xscale','x scale',sc,st.xlog?'log':'linear');add('yscale','y scale',sc,st.ylog?'log':'linear');
  Object.keys(sel).forEach(function(k){sel[k].addEventListener('change',function(){
    var v=sel[k].value;
    if(k==='x'){st.x=v;st.xlog=pick(spec.x,v).log;sel.xscale.value=st.xlog?'log':'linear';}
    else if(k==='y'){st.y=v;st.ylog=pick(spec.y,v).log;sel.yscale.value=st.ylog?'log':'linear';}
    else if(k==='subset'){st.subset=v;}
    else if(k==='xscale'){st.xlog=v==='log';}else if(k==='yscale'){st.ylog=v==='log';}
    draw(spec,gd,st);});});
  charts[spec.id]={spec:spec,gd:gd,state:st};
  pending.push(draw(spec,gd,st));
});
window.posebenchCharts=charts;
Promise.all(pending).then(function(){document.body.setAttribute('data-charts-ready',String(pending.length));},
  function(e){document.body.setAttribute('data-charts-ready','error');console.error('chart failed: '+e);});
})();
"""


def _json_script(obj) -> str:
    """JSON safe inside <script>: no '<' at all (a '</script>' or '<!--' in a string cannot end or confuse the
    element); JSON.parse turns the escape back into '<'. '<' only ever occurs inside JSON strings."""
    return json.dumps(obj, allow_nan=False, ensure_ascii=False).replace("<", "\\u003c")


def unavailable() -> str | None:
    """None when the page can be built; else a "not run" note saying why (plotly is not installed)."""
    try:
        import plotly.offline  # noqa: F401
    except ImportError as e:
        return (f"interactive page ({e}; `bash .ci/install-deps.sh` installs reports/requirements.txt into .venv)")
    return None


def plotly_js() -> str:
    import plotly.offline  # the pinned plotly package ships the matching plotly.min.js
    return plotly.offline.get_plotlyjs()


def render_page(sections, generated: str, plotly_source: str | None = None) -> str:
    """sections: [{"id", "title", "charts": [spec], "missing": text or None}]. Returns the whole HTML page."""
    e = lambda t: html.escape(str(t), quote=True)  # noqa: E731
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>posebench report — interactive</title><style>{CSS}{PAGE_CSS}</style>",
           f"<script>{plotly_source if plotly_source is not None else plotly_js()}</script></head><body>",
           "<h1>posebench report — interactive</h1>", f"<p>{e(generated)}</p>",
           "<p>Hover a point for its setting and numbers; choose the axes and log or linear scales above each "
           "chart; click a legend entry to hide or show that method (double-click: show only it); drag to zoom, "
           "double-click the plot to zoom back out. Our methods have filled markers and solid lines, peers (other "
           'libraries) open markers and dashed lines. Static pictures and tables: <a href="index.html">index.html</a>.'
           "</p>", "<nav><ul>"]
    # Sections with no chart are not listed or drawn: one line names them, as on index.html.
    empty = [s for s in sections if not s["charts"]]
    sections = [s for s in sections if s["charts"]]
    out += [f'<li><a href="#{e(s["id"])}">{e(s["title"])}</a></li>' for s in sections]
    out.append("</ul></nav>")
    if empty:
        out.append('<p class="missing" id="notrun">Not run: ' + "; ".join(
            f'{e(s["title"])} ({e(s.get("run") or "make bench")})' for s in empty) + ".</p>")
    for s in sections:
        out.append(f'<section id="{e(s["id"])}"><h2>{e(s["title"])}</h2>')
        for c in s["charts"]:
            out.append(f'<div class="chart" id="{e(c["id"])}"><h3>{e(c["title"])}</h3>'
                       f'<p class="tcap">{e(c["caption"])}</p><div class="controls"></div><div class="plot"></div>'
                       f'<script type="application/json" class="chart-spec">{_json_script(c)}</script></div>')
        out.append("</section>")
    out.append(f"<script>{PAGE_JS}</script></body></html>")
    return "\n".join(out) + "\n"


def build_sections(res):
    """The page's sections from loaded Results: accuracy, scaling, transitions, streams (each may be empty)."""
    ok = res.ok_records()
    stream_ok = [r for r in res.streams if r.get("status", "ok") == "ok"]
    summary = res.transitions
    looks = Looks(series_order(res))
    peers = frozenset(str(r.get("method")) for r in res.records if metrics.is_peer(r)) | frozenset(
        metrics.series_key(r) for r in res.records if metrics.is_peer(r))
    return [
        {"id": "accuracy", "title": "Accuracy vs speed", "charts": accuracy_charts(ok, looks),
         "missing": "not run: search runs (no ok search records)", "run": "make bench"},
        {"id": "scaling", "title": "Scaling with database size", "charts": scaling_charts(ok, looks),
         "missing": "not run: scaling (no search records with scale_of)", "run": "make scaling"},
        {"id": "transitions", "title": "Transition scores vs search latency",
         "charts": (transition_charts(summary, looks, peers) + scenario_charts(summary, looks, peers)
                    if summary else []),
         "missing": "not run: transitions (no summary.json with methods)", "run": "make bench"},
        {"id": "streams", "title": "Streams: warm-started exact search against frame rate",
         "charts": stream_charts(stream_ok, looks), "missing": "not run: streams (no ok stream records)",
         "run": "make streams"},
    ]


def write_interactive(res, out_dir: str, generated: str) -> dict:
    """Writes out_dir/interactive.html. Returns {"file", "charts": [chart ids], "sections": [...]}."""
    sections = build_sections(res)
    durable.write_text(os.path.join(out_dir, FILE), render_page(sections, generated))
    return {"file": FILE, "charts": [c["id"] for s in sections for c in s["charts"]], "sections": sections}
