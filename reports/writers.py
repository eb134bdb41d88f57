"""HTML and Markdown renderers for the report document.

Document model (built by build.py): {"title", "generated", "sections": [{"id", "title", "blocks": [...]}]}
with blocks {"type": "text", "text"}, {"type": "missing", "text"} (an input that was not run),
{"type": "list", "items"}, {"type": "link", "text", "href", "label"} (a page beside this one),
{"type": "figure", "file", "title", "caption"}, {"type": "table", ...Table},
{"type": "notrun", "items": [{"title", "run"}]} (the one line naming every section that was not run).
A table may carry "titles" (hover text per cell, same shape as rows; "" for none), "footnotes" (lines
under it) and "class". A section with "lead": True is placed before the table of contents, so the first
screen holds it.
The HTML is one static file with inline CSS; images are referenced by relative name (they sit beside
it); no external URL anywhere. A few lines of inline script mark images that failed to load (a banner,
and data-broken-images on <body>, which the headless-browser test reads).
"""

from __future__ import annotations

import html

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;max-width:1200px;
padding:1em 2em;color:#222;line-height:1.4}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
nav ul{columns:2;font-size:.9em}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.85em;color:#555}
table{border-collapse:collapse;font-size:.8em;margin:.5em 0 1.5em}
th,td{border:1px solid #ddd;padding:.2em .5em;text-align:left;vertical-align:top;white-space:nowrap}
th{background:#f4f4f4}td.long{white-space:normal;overflow-wrap:anywhere;min-width:20em;max-width:40em}
.tablewrap{overflow-x:auto}
.missing{background:#fff6e0;border-left:4px solid #e0a000;padding:.3em .8em}
.tcap{font-size:.85em;color:#555;margin:0}
#broken{display:none;background:#fde;border:1px solid #c00;padding:.5em}
h1.lead{font-size:1.3em;margin:.3em 0}p.gen{font-size:.75em;color:#666;margin:0}
section.lead h2{margin-top:.5em;font-size:1.15em}section.lead h3{margin:.25em 0 .05em;font-size:.92em}
table.answer{font-size:.78em;margin:.1em 0 .3em}table.answer td{padding:.1em .4em}
table.answer td:nth-child(3){font-weight:600}
.foot{font-size:.68em;color:#555;margin:0 0 .15em;white-space:normal}
.notrun{font-size:.8em;color:#555;border-left:4px solid #e0a000;padding:.05em .6em;margin:.2em 0}
.sentence{font-size:.9em;margin:.2em 0}
section.lead>p{font-size:.8em;color:#444;margin:.3em 0}
"""

SCRIPT = """
window.addEventListener('load',function(){
  var bad=[];document.querySelectorAll('img').forEach(function(i){
    if(!(i.complete&&i.naturalWidth>0))bad.push(i.getAttribute('src'));});
  document.body.setAttribute('data-broken-images',String(bad.length));
  document.body.setAttribute('data-images',String(document.images.length));
  if(bad.length){var b=document.getElementById('broken');b.style.display='block';
    b.textContent='Missing images (keep them beside index.html): '+bad.join(', ');}
});
"""


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def render_html(doc) -> str:
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>{_e(doc['title'])}</title><style>{CSS}</style></head><body>",
           '<div id="broken"></div>', f'<h1 class="lead">{_e(doc["title"])}</h1>',
           f'<p class="gen">{_e(doc["generated"])}</p>']
    lead = [s for s in doc["sections"] if s.get("lead")]
    rest = [s for s in doc["sections"] if not s.get("lead")]
    for s in lead:
        out.append(_html_section(s, ' class="lead"'))
    out.append("<nav><ul>")
    out += [f'<li><a href="#{_e(s["id"])}">{_e(s["title"])}</a></li>' for s in rest]
    out.append("</ul></nav>")
    for s in rest:
        out.append(_html_section(s, ""))
    out.append(f"<script>{SCRIPT}</script></body></html>")
    return "\n".join(out) + "\n"


def _html_section(s, cls) -> str:
    return "\n".join([f'<section id="{_e(s["id"])}"{cls}><h2>{_e(s["title"])}</h2>'] +
                     [_html_block(b) for b in s["blocks"]] + ["</section>"])


def notrun_text(items) -> str:
    """The one line naming the sections not run and what runs each."""
    return "Not run: " + "; ".join(f"{i['title']} ({i['run']})" for i in items) + "."


def _html_block(b) -> str:
    t = b["type"]
    if t == "notrun":
        parts = "; ".join(f'<span title="{_e(" / ".join(i.get("notes") or []))}">{_e(i["title"])}</span> '
                          f"(<code>{_e(i['run'])}</code>)" for i in b["items"])
        return f'<p class="notrun" id="notrun">Not run: {parts}.</p>'
    if t == "sentence":
        return f'<p class="sentence">{_e(b["text"])}</p>'

    if t == "text":
        return f"<p>{_e(b['text'])}</p>"
    if t == "missing":
        return f'<p class="missing">{_e(b["text"])}</p>'
    if t == "link":  # a page beside this one (relative href, never a URL)
        return f'<p>{_e(b["text"])}<a href="{_e(b["href"])}">{_e(b["label"])}</a></p>'
    if t == "list":
        return "<ul>" + "".join(f"<li>{_e(i)}</li>" for i in b["items"]) + "</ul>"
    if t == "figure":
        return (f'<figure><img src="{_e(b["file"])}" alt="{_e(b["title"])}" loading="eager">'
                f'<figcaption><b>{_e(b["title"])}.</b> {_e(b["caption"])}</figcaption></figure>')
    if t == "table":
        head = "".join(f"<th>{_e(h)}</th>" for h in b["headers"])
        titles = b.get("titles") or [[] for _ in b["rows"]]
        body = "".join("<tr>" + "".join(_td(c, (tr[i] if i < len(tr) else "")) for i, c in enumerate(r)) + "</tr>"
                       for r, tr in zip(b["rows"], titles))
        cap = f'<p class="tcap">{_e(b["caption"])}</p>' if b.get("caption") else ""
        cls = f' class="{_e(b["class"])}"' if b.get("class") else ""
        foot = (f'<p class="foot">{" · ".join(_e(f) for f in b["footnotes"])}</p>' if b.get("footnotes") else "")
        return (f"<h3>{_e(b['title'])}</h3>{cap}<div class=\"tablewrap\"><table{cls}><thead><tr>{head}</tr></thead>"
                f"<tbody>{body}</tbody></table></div>{foot}")
    raise ValueError(f"unknown block type {t!r}")


def _td(cell, title="") -> str:
    """Short cells stay on one line (numbers never wrap); long text wraps. `title`: hover text."""
    t = f' title="{_e(title)}"' if title else ""
    return f'<td class="long"{t}>{_e(cell)}</td>' if len(str(cell)) > 40 else f"<td{t}>{_e(cell)}</td>"


def _md(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render_markdown(doc) -> str:
    out = [f"# {doc['title']}", "", doc["generated"], ""]
    for s in doc["sections"]:
        out += [f"## {s['title']}", ""]
        for b in s["blocks"]:
            t = b["type"]
            if t == "text":
                out += [b["text"], ""]
            elif t == "missing":
                out += [f"> **{b['text']}**", ""]
            elif t == "notrun":
                out += [f"> {notrun_text(b['items'])}", ""]
            elif t == "sentence":
                out += [f"**{b['text']}**", ""]
            elif t == "link":
                out += [f"{b['text']}[{_md(b['label'])}]({b['href']})", ""]
            elif t == "list":
                out += [f"- {i}" for i in b["items"]] + [""]
            elif t == "figure":
                out += [f"![{_md(b['title'])}]({b['file']})", "", f"*{b['title']}.* {b['caption']}", ""]
            elif t == "table":
                out += [f"### {b['title']}", ""]
                if b.get("caption"):
                    out += [b["caption"], ""]
                out.append("| " + " | ".join(_md(h) for h in b["headers"]) + " |")
                out.append("|" + "---|" * len(b["headers"]))
                out += ["| " + " | ".join(_md(c) for c in r) + " |" for r in b["rows"]]
                out.append("")
                if b.get("footnotes"):
                    out += [f"{f}  " for f in b["footnotes"]] + [""]
    return "\n".join(out) + "\n"
