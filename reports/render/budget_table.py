"""The expected increments' uncertainty budget as a table (report.md and report.html): per measured axis
reading, u(e) and each kind of term's contribution (result.json `measurements[].budget`, engine/model/
budget.py). Nothing when the station declares no table errors."""

from __future__ import annotations

import html as _html

from tiltlab.engine.model.table_errors.budget import TERMS
from tiltlab.reports.analysis.measurements import AXES, fmt_g

HEAD = ("#", "axis", "expected", "u(e)", "u(e) / |e|") + TERMS + ("second order", "dominant")
INTRO = ("The expected increments' uncertainty from the table's declared errors (table.errors; GUM first order "
         "with the second-order term added), each kind's 1σ contribution; the verdict's bounds combine it with σ.")


def rows(result: dict) -> list[tuple[str, ...]]:
    out = []
    for m in result["measurements"]:
        b = m.get("budget")
        if not b:
            continue
        for a in AXES:
            if a not in m["axes"]:
                continue
            e, u = m["expected_g"].get(a), b["combined_g"][a]
            rel = f"{100 * u / abs(e):.3g} %" if e else "—"
            out.append((str(m["id"]), a, fmt_g(e), fmt_g(u), rel, *(fmt_g(b["terms_g"][k][a]) for k in TERMS),
                        fmt_g(b["second_order_g"][a]), b["dominant"][a] or "—"))
    return out


def markdown_lines(result: dict) -> list[str]:
    rs = rows(result)
    if not rs:
        return []
    return (["", "## Uncertainty budget of the expected increments", "", INTRO, "",
             "| " + " | ".join(HEAD) + " |", "|" + "---|" * len(HEAD)]
            + ["| " + " | ".join(r) + " |" for r in rs])


def html_parts(result: dict) -> list[str]:
    rs = rows(result)
    if not rs:
        return []
    esc = _html.escape
    return (["<h2>Uncertainty budget of the expected increments</h2>", f"<p>{esc(INTRO)}</p>",
             '<table id="budget"><tr>' + "".join(f"<th>{esc(h)}</th>" for h in HEAD) + "</tr>"]
            + ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rs] + ["</table>"])
