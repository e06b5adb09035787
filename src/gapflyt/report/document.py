"""The report as data: sections of paragraphs, tables, figures and notes.

Experiments build a :class:`Document`; :mod:`.writers` turn the same document
into HTML and Markdown, so the two pages cannot disagree.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Table", "Figure", "Note", "Section", "Document"]


@dataclass
class Table:
    """A table with a caption and the provenance line every table carries.

    Attributes
    ----------
    caption : str
    columns : list of str
    rows : list of list of str
        Cells already formatted.
    provenance : str
        Seeds, parameters, package version and machine.
    """

    caption: str
    columns: list[str]
    rows: list[list[str]]
    provenance: str = ""


@dataclass
class Figure:
    """A PNG written beside the page, referenced by its relative path."""

    path: str
    caption: str
    provenance: str = ""


@dataclass
class Note:
    """A paragraph of text (e.g. why a section was skipped)."""

    text: str


@dataclass
class Section:
    """A titled part of the report; `anchor` is its HTML id."""

    anchor: str
    title: str
    blocks: list = field(default_factory=list)

    def add(self, block) -> None:
        self.blocks.append(block)


@dataclass
class Document:
    """The whole report: title, header paragraphs and sections."""

    title: str
    header: list[str] = field(default_factory=list)
    sections: list[Section] = field(default_factory=list)

    def figures(self) -> list[Figure]:
        """Every figure of every section, in order."""
        return [b for s in self.sections for b in s.blocks if isinstance(b, Figure)]
