"""Small HTML builders for the report: escaped cells, tables and key-value lists."""

from __future__ import annotations

import html
import json
from typing import Any, Iterable, Sequence


def esc(v: Any) -> str:
    """Text of ``v`` for HTML (numbers formatted, None as an em dash)."""
    if v is None:
        return "&mdash;"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v != v:
            return "&mdash;"
        return f"{v:,.4g}" if abs(v) < 1e4 else f"{v:,.0f}"
    return html.escape(str(v))


def table(header: Sequence[str], rows: Iterable[Sequence[Any]], left: int = 1, total: Sequence[Any] | None = None,
          raw: bool = False) -> str:
    """An HTML table; the first ``left`` columns are left-aligned; ``total`` is a bold last row."""
    def cells(r, tag):
        return "".join(f'<{tag}{" class=l" if i < left else ""}>{v if raw else esc(v)}</{tag}>'
                       for i, v in enumerate(r))
    out = ["<table><tr>" + "".join(f'<th{" class=l" if i < left else ""}>{html.escape(h)}</th>'
                                   for i, h in enumerate(header)) + "</tr>"]
    out += [f"<tr>{cells(r, 'td')}</tr>" for r in rows]
    if total is not None:
        out.append(f'<tr class="total">{cells(total, "td")}</tr>')
    out.append("</table>")
    return "".join(out)


def kv(pairs: Iterable[tuple[str, Any]]) -> str:
    """A two-column key/value table."""
    return table(("quantity", "value"), pairs)


def pre_json(obj: Any) -> str:
    """Pretty JSON in a <pre> block."""
    return f"<pre>{html.escape(json.dumps(obj, indent=2, sort_keys=True, default=str))}</pre>"
