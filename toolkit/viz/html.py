"""Self-contained HTML pages: a stylesheet, tables and a page frame (no network, no scripts)."""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px;color:#222;max-width:1200px}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;font-size:0.9em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f3f3f3}td.l,th.l{text-align:left}.ok{color:#1a7f1a}.bad{color:#b00020}
.gallery{display:flex;flex-wrap:wrap;gap:10px}.card{font-size:0.8em;text-align:center}
.card img{display:block;border:1px solid #ccc}.muted{color:#777;font-size:0.85em}
"""

OK = '<span class="ok">yes</span>'
BAD = '<span class="bad">no</span>'


class Raw(str):
    """A cell value that is already HTML (not escaped)."""


def status(text: str, good: bool) -> Raw:
    """A coloured status cell."""
    return Raw(f'<span class="{"ok" if good else "bad"}">{html.escape(text)}</span>')


def table(header: Sequence[str], rows: Sequence[Sequence], left: int = 1) -> str:
    """An HTML table; the first ``left`` columns are left-aligned, floats show 3 decimals,
    :class:`Raw` cells are inserted as they are and everything else is escaped."""
    th = "".join(f'<th class="l">{html.escape(str(h))}</th>' if i < left else f"<th>{html.escape(str(h))}</th>"
                 for i, h in enumerate(header))
    body = []
    for r in rows:
        tds = []
        for i, v in enumerate(r):
            cls = ' class="l"' if i < left else ""
            text = v if isinstance(v, Raw) else html.escape(f"{v:.3f}" if isinstance(v, float) else str(v))
            tds.append(f"<td{cls}>{text}</td>")
        body.append("<tr>" + "".join(tds) + "</tr>")
    return f"<table><tr>{th}</tr>{''.join(body)}</table>"


def img_tag(data: bytes | str, mime: str = "image/png", **attrs) -> str:
    """An ``<img>`` with the image embedded (``data``: bytes, or base64 text already)."""
    b64 = data if isinstance(data, str) else base64.b64encode(data).decode("ascii")
    extra = "".join(f' {k}="{html.escape(str(v))}"' for k, v in attrs.items())
    return f'<img src="data:{mime};base64,{b64}"{extra}>'


def page(title: str, sections: Sequence[tuple[str, str]], facts: Mapping[str, str] | None = None) -> str:
    """A self-contained page: title, a facts list, then named HTML sections."""
    fact_html = "".join(f"<li><b>{html.escape(k)}</b>: {html.escape(str(v))}</li>" for k, v in (facts or {}).items())
    body = "".join(f"<h2>{html.escape(name)}</h2>{content}" for name, content in sections)
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body><h1>{html.escape(title)}</h1><ul>{fact_html}</ul>{body}</body></html>")
