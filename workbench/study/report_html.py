"""The study report as one self-contained HTML page: the verdict matrix and findings first, then tables a
reader can sort and filter, figures embedded as PNG, and a small embedded script (no network fetches).

Tables: a click on a header sorts by that column (numbers by value, text alphabetically; again reverses);
the box above a table keeps the rows containing every word typed. Tables longer than
:data:`COLLAPSE_ROWS` rows start collapsed. A link to a figure (``#fig-…``) opens what hides it.
"""

from __future__ import annotations

import base64
import html
import math
import numbers
from pathlib import Path

import numpy as np

from workbench.analysis.verdict import CRITERIA, PASS

__all__ = ["page", "matrix", "table", "figure", "anchor", "codes", "inline", "number", "CODES", "COLLAPSE_ROWS"]

#: Tables with more rows than this start collapsed.
COLLAPSE_ROWS = 20
#: Short codes of the criteria in the matrix's cells.
CODES = {"stick-slip": "SS", "poor tracking": "TRK", "top-drive oscillation": "TD", "torque oscillation": "TQ",
         "torque saturation": "SAT", "rate limiting": "RATE", "solver failures": "SOLV", "fallback": "FB"}
assert set(CODES) == {c.name for c in CRITERIA}

_STYLE = """
body{font-family:system-ui,sans-serif;margin:12px 20px;color:#222;font-size:14px}
h1{font-size:20px;margin:4px 0}h2{font-size:16px;margin:18px 0 6px}p.lede{margin:2px 0 8px;color:#444}
.first{display:flex;gap:24px;align-items:flex-start;flex-wrap:wrap}
.first>div.m{flex:0 0 auto}.first>div.f{flex:1 1 380px;min-width:300px}
table{border-collapse:collapse;font-size:12px;margin:4px 0}
td,th{border:1px solid #ccc;padding:2px 6px}th{background:#eee;text-align:left}
td.n{text-align:right;font-variant-numeric:tabular-nums}
table.sortable th{cursor:pointer;user-select:none}
th[aria-sort=ascending]::after{content:" \\25B2"}th[aria-sort=descending]::after{content:" \\25BC"}
table.matrix td{padding:0;text-align:center;font-size:11px}table.matrix td.name{padding:2px 6px;
 text-align:left;white-space:nowrap}table.matrix th{text-align:center;font-size:11px}table.matrix th.plant{font-weight:400}
table.matrix td a{display:block;padding:3px 4px;color:#111;text-decoration:none;min-width:34px;max-width:62px}
td.cell.pass{background:#c9ecc9}td.cell.fail{background:#f4bcbc}td.cell.mixed{background:#f6dfa4}
td.cell.error{background:#ddd}td.cell.differs{outline:2px solid #b00000;outline-offset:-2px;font-weight:700}
.legend{font-size:12px;color:#444;margin:4px 0}caption.legend{caption-side:bottom;text-align:left}
ul.findings{margin:4px 0;padding-left:18px}ul.findings li{margin:3px 0}
input.filter{margin:4px 0;padding:2px 4px;width:320px}
details>summary{cursor:pointer;font-weight:600;margin:6px 0}
img{max-width:100%}.target{outline:3px solid #e0a000}
"""

_SCRIPT = r"""
(function(){
function key(td){var v=td.getAttribute('data-v');if(v!==null&&v!==''&&!isNaN(+v))return[0,+v];
 return[1,td.textContent.trim().toLowerCase()];}
function cmp(a,b){if(a[0]!==b[0])return a[0]-b[0];if(a[0]===0)return a[1]-b[1];return a[1]<b[1]?-1:a[1]>b[1]?1:0;}
document.querySelectorAll('table.sortable').forEach(function(t){
 var ths=t.tHead.rows[0].cells;
 Array.prototype.forEach.call(ths,function(th,i){th.addEventListener('click',function(){
  var body=t.tBodies[0],rows=Array.prototype.slice.call(body.rows);
  var asc=th.getAttribute('aria-sort')!=='ascending';
  Array.prototype.forEach.call(ths,function(h){h.removeAttribute('aria-sort');});
  th.setAttribute('aria-sort',asc?'ascending':'descending');
  rows.sort(function(a,b){var c=cmp(key(a.cells[i]),key(b.cells[i]));return asc?c:-c;});
  rows.forEach(function(r){body.appendChild(r);});});});});
document.querySelectorAll('input.filter').forEach(function(box){
 var t=document.getElementById(box.getAttribute('data-table'));var note=box.nextElementSibling;
 box.addEventListener('input',function(){var words=box.value.toLowerCase().split(/\s+/).filter(Boolean);var shown=0;
  Array.prototype.forEach.call(t.tBodies[0].rows,function(r){var text=r.textContent.toLowerCase();
   var keep=words.every(function(w){return text.indexOf(w)>=0;});r.style.display=keep?'':'none';if(keep)shown++;});
  note.textContent=shown+' of '+t.tBodies[0].rows.length+' rows';});});
function reveal(){var id=decodeURIComponent(location.hash.slice(1));var el=id&&document.getElementById(id);if(!el)return;
 for(var p=el;p;p=p.parentElement){if(p.tagName==='DETAILS')p.open=true;}
 document.querySelectorAll('.target').forEach(function(e){e.classList.remove('target');});
 el.classList.add('target');el.scrollIntoView();}
window.addEventListener('hashchange',reveal);reveal();
})();
"""


def anchor(kind: str, *parts: str) -> str:
    """An element id from ``kind`` and names: letters, digits and dashes only."""
    text = "-".join([kind, *parts]).lower()
    return "".join(ch if ch.isalnum() else "-" for ch in text)


def number(value, digits: int = 3) -> str:
    """``value`` rounded to ``digits`` significant digits for a reader ("–" for a missing value)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, str):
        return value
    value = float(value)
    if math.isinf(value):
        return "∞" if value > 0 else "−∞"
    if value.is_integer() and abs(value) < 1e5:
        return str(int(value))
    if 1e-4 <= abs(value) < 1e5:
        places = max(0, digits - 1 - math.floor(math.log10(abs(value))))
        return f"{value:.{places}f}"
    return f"{value:.{digits - 1}e}"


def _cell(value) -> str:
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        raw = "" if isinstance(value, float) and math.isnan(value) else repr(float(value))
        return f'<td class="n" data-v="{raw}">{html.escape(number(value))}</td>'
    return f"<td>{html.escape(number(value))}</td>"


def table(table_id: str, columns: list[str], rows: list[list], caption: str = "") -> str:
    """A sortable, filterable table (``columns``: header texts with units; ``rows``: values, numbers
    rounded for display and sorted by value); collapsed when longer than :data:`COLLAPSE_ROWS`."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "\n".join("<tr>" + "".join(_cell(v) for v in row) + "</tr>" for row in rows)
    inner = (f'<input class="filter" data-table="{table_id}" placeholder="filter rows: type words"> '
             f'<span class="count">{len(rows)} rows</span>'
             f'<table class="sortable" id="{table_id}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>')
    summary = html.escape(caption or table_id) + f" ({len(rows)} rows)"
    opened = "" if len(rows) > COLLAPSE_ROWS else " open"
    return f"<details{opened}><summary>{summary}</summary>{inner}</details>"


def codes(verdict: str) -> str:
    """A verdict in the matrix's short codes: ✓ for a pass, else the failed criteria's :data:`CODES`."""
    if verdict == PASS:
        return "✓"
    return " ".join(CODES.get(name, name) for name in verdict.split(", "))


def matrix(cells_by_case: dict, controllers: list[str], scenarios: list[str], plants: list[str], reference: str,
           links: dict) -> str:
    """The verdict matrix: a row per controller, a column group per scenario with a coloured cell per plant
    (in ``plants`` order), outlined and marked ≠ where its verdict differs from the reference's; each cell
    links to ``links[(controller, scenario)]``."""
    n = len(plants)
    head = ('<tr><th rowspan="2">controller</th>'
            + "".join(f'<th colspan="{n}" class="group">{html.escape(s)}</th>' for s in scenarios) + "</tr><tr>"
            + "".join(f'<th class="plant">{html.escape(p)}</th>' for _ in scenarios for p in plants) + "</tr>")
    rows = []
    for controller in controllers:
        tds = [f'<td class="name">{html.escape(controller)}</td>']
        for scenario in scenarios:
            cells = {c.plant: c for c in cells_by_case.get((controller, scenario), [])}
            link = links.get((controller, scenario), "")
            for plant in plants:
                c = cells.get(plant)
                if c is None or c.total == 0:
                    tds.append('<td class="cell error">–</td>')
                    continue
                label = codes(c.verdict) if c.total == 1 else f"{c.passed}/{c.total - c.failed_runs}"
                if c.total == 1 and c.failed_runs:
                    label = "error"
                note = f"{controller} on {scenario}, {c.plant}: {c.verdict}"
                if c.disagree:
                    note += f" — differs from {reference}" + (
                        f" at {c.disagree} of {c.compared} grid points" if c.total > 1 else "")
                    label += " ≠"
                differs = " differs" if c.disagree else ""
                href = f' href="#{link}"' if link else ""
                tds.append(f'<td class="cell {c.state}{differs}" title="{html.escape(note)}">'
                           f'<a{href} data-plant="{html.escape(c.plant)}">{html.escape(label)}</a></td>')
        rows.append("<tr>" + "".join(tds) + "</tr>")
    legend = ("Green: passes every criterion (✓); red: fails, with the failed criteria's codes ("
              + ", ".join(f"{code} {name}" for name, code in CODES.items())
              + "); amber: some grid points fail (k/n pass); outlined and ≠: the verdict differs from the "
              f"reference plant <b>{html.escape(reference)}</b>'s on the same case. Each cell links to the "
              "case's figure; hover for the verdict in words.")
    return (f'<table class="matrix" id="verdict-matrix"><caption class="legend">{legend}</caption><thead>{head}'
            '</thead><tbody>' + "".join(rows) + "</tbody></table>")


def figure(title: str, figure_id: str, png: Path) -> str:
    """A report section holding the figure ``png`` embedded as base64, titled, with the anchor ``figure_id``."""
    data = base64.b64encode(Path(png).read_bytes()).decode()
    return (f'<section id="{figure_id}"><h3>{html.escape(title)}</h3>'
            f'<img alt="{html.escape(title)}" src="data:image/png;base64,{data}"></section>')


def inline(text: str) -> str:
    """Escape, then **bold** and `code`."""
    text = html.escape(text)
    parts = text.split("**")
    text = "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts))
    parts = text.split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def page(title: str, body: list[str]) -> str:
    """The whole page: ``body`` fragments in order, the style and the script embedded."""
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{_STYLE}</style></head><body>" + "\n".join(body)
            + f"<script>{_SCRIPT}</script></body></html>")
