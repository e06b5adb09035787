"""HTML and Markdown renderings of a :class:`~.document.Document`.

The HTML page is self-contained apart from its PNG figures, which lie beside
it and are referenced by relative paths (so the folder can be moved or
served as is); it has no scripts and no external style sheets.
"""

from __future__ import annotations

import html
from pathlib import Path

from gapflyt.report.document import Document, Figure, Note, Table

__all__ = ["to_html", "to_markdown", "write_document"]

_STYLE = """
body { font-family: sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 0.2em; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 3px 8px; }
td { text-align: right; } td:first-child { text-align: left; }
th { background: #eee; }
caption { caption-side: top; text-align: left; font-weight: bold; padding-bottom: 0.3em; }
figure { margin: 1em 0; } img { max-width: 100%; border: 1px solid #ddd; }
.prov { color: #666; font-size: 0.8em; margin: 0.2em 0 1.2em; }
nav a { margin-right: 1em; }
"""


def _esc(text: str) -> str:
    return html.escape(str(text), quote=True)


def _html_block(block) -> str:
    if isinstance(block, Table):
        head = "".join(f"<th>{_esc(c)}</th>" for c in block.columns)
        body = "".join("<tr>" + "".join(f"<td>{_esc(c)}</td>" for c in row) + "</tr>" for row in block.rows)
        prov = f'<p class="prov">{_esc(block.provenance)}</p>' if block.provenance else ""
        return f"<table><caption>{_esc(block.caption)}</caption><tr>{head}</tr>{body}</table>{prov}"
    if isinstance(block, Figure):
        prov = f'<p class="prov">{_esc(block.provenance)}</p>' if block.provenance else ""
        return (f'<figure><img src="{_esc(block.path)}" alt="{_esc(block.caption)}">'
                f"<figcaption>{_esc(block.caption)}</figcaption></figure>{prov}")
    if isinstance(block, Note):
        return f"<p>{_esc(block.text)}</p>"
    raise TypeError(f"unknown block {type(block).__name__}")


def to_html(doc: Document) -> str:
    """The document as one HTML page (figures by relative path)."""
    nav = " ".join(f'<a href="#{_esc(s.anchor)}">{_esc(s.title)}</a>' for s in doc.sections)
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_esc(doc.title)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{_esc(doc.title)}</h1>", *(f"<p>{_esc(p)}</p>" for p in doc.header), f"<nav>{nav}</nav>",
    ]
    for section in doc.sections:
        parts.append(f'<section id="{_esc(section.anchor)}"><h2>{_esc(section.title)}</h2>')
        parts.extend(_html_block(b) for b in section.blocks)
        parts.append("</section>")
    parts.append("</body></html>")
    return "\n".join(parts)


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _md_block(block) -> str:
    if isinstance(block, Table):
        lines = [f"**{block.caption}**", "", "| " + " | ".join(_md_cell(c) for c in block.columns) + " |",
                 "| --- |" + " ---: |" * (len(block.columns) - 1)]
        lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in block.rows]
        if block.provenance:
            lines += ["", f"<sub>{block.provenance}</sub>"]
        return "\n".join(lines)
    if isinstance(block, Figure):
        text = f"![{block.caption}]({block.path})\n\n*{block.caption}*"
        return text + (f"\n\n<sub>{block.provenance}</sub>" if block.provenance else "")
    if isinstance(block, Note):
        return block.text
    raise TypeError(f"unknown block {type(block).__name__}")


def to_markdown(doc: Document) -> str:
    """The same document as Markdown (GitHub flavour)."""
    parts = [f"# {doc.title}", *doc.header]
    for section in doc.sections:
        parts.append(f"## {section.title}")
        parts.extend(_md_block(b) for b in section.blocks)
    return "\n\n".join(parts) + "\n"


def write_document(doc: Document, out_dir: Path, stem: str = "report") -> tuple[Path, Path]:
    """Write the document as ``stem.html`` and ``stem.md`` into `out_dir` (created if needed).

    Parameters
    ----------
    doc : Document
    out_dir : Path
        The figures' relative paths are taken from here.
    stem : str
        File name without its extension.

    Returns
    -------
    (Path, Path)
        The HTML and the Markdown file.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    html_path, md_path = out_dir / f"{stem}.html", out_dir / f"{stem}.md"
    html_path.write_text(to_html(doc), encoding="utf-8")
    md_path.write_text(to_markdown(doc), encoding="utf-8")
    return html_path, md_path
