"""Self-contained HTML reports: figures embedded as PNG data URIs, no external resources, so
a report is one file a person opens in any browser."""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path

from phm.data.files import atomic_write


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (files only, no display). Imported here, on
    first drawing, not at module top: matplotlib is slow to import and its backend must be
    chosen before pyplot is loaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_data_uri(fig) -> str:
    """PNG of a matplotlib figure as a data URI (the figure is closed)."""
    plt = pyplot()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


_STYLE = """
body { font-family: -apple-system, Segoe UI, Helvetica, Arial, sans-serif; margin: 2em auto; max-width: 980px;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 1.6em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 0.6em 0; } td, th { border: 1px solid #ccc; padding: 0.25em 0.6em; }
th { background: #f3f3f3; text-align: left; } figure { margin: 1em 0; } img { max-width: 100%; }
.note { color: #666; font-size: 0.9em; }
"""


class HtmlReport:
    """Build a report section by section; ``write(path)`` writes one self-contained file."""

    def __init__(self, title: str):
        self.title = title
        self._parts: list[str] = []

    def heading(self, text: str) -> None:
        self._parts.append(f"<h2>{html.escape(text)}</h2>")

    def paragraph(self, text: str, note: bool = False) -> None:
        cls = ' class="note"' if note else ""
        self._parts.append(f"<p{cls}>{html.escape(text)}</p>")

    def link(self, text: str, href: str) -> None:
        self._parts.append(f'<p><a href="{html.escape(href)}">{html.escape(text)}</a></p>')

    def table(self, rows: list[dict] | dict, caption: str | None = None) -> None:
        if isinstance(rows, dict):
            rows = [{"quantity": k, "value": v} for k, v in rows.items()]
        if not rows:
            return
        cols = list(rows[0])
        head = "".join(f"<th>{html.escape(str(c))}</th>" for c in cols)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(r.get(c)))}</td>" for c in cols) + "</tr>"
                       for r in rows)
        cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
        self._parts.append(f"<table>{cap}<tr>{head}</tr>{body}</table>")

    def figure(self, fig, caption: str, alt: str | None = None) -> None:
        uri = figure_data_uri(fig)
        self._parts.append(f'<figure><img src="{uri}" alt="{html.escape(alt or caption)}">'
                           f"<figcaption>{html.escape(caption)}</figcaption></figure>")

    def json_block(self, data: dict) -> None:
        self._parts.append("<pre>" + html.escape(json.dumps(data, indent=2, default=str)) + "</pre>")

    def render(self) -> str:
        return ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{html.escape(self.title)}</title><style>{_STYLE}</style></head><body>"
                f"<h1>{html.escape(self.title)}</h1>" + "\n".join(self._parts) + "</body></html>")

    def write(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write(path, lambda tmp: tmp.write_text(self.render(), encoding="utf-8"))


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)
