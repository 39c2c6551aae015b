"""The tables, headings and images of an HTML page, with the standard library's parser."""
from __future__ import annotations

from html.parser import HTMLParser


class PageContents(HTMLParser):
    """``tables`` (rows of cell texts, in page order, each under ``table_sections``: the id of
    the h2 above it), ``headings`` (h1/h2 texts), ``images`` (attributes of each img),
    ``banner`` (the banner's text, '' if none)."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.tables: list[list[list[str]]] = []
        self.table_sections: list[str] = []
        self.headings: list[str] = []
        self.images: list[dict] = []
        self.banner = ''
        self._section = ''
        self._heading: list[str] | None = None
        self._cell: list[str] | None = None
        self._in_banner = 0
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag in ('h1', 'h2'):
            self._heading = []
            self._section = attrs.get('id', self._section)
        elif tag == 'table':
            self.tables.append([])
            self.table_sections.append(self._section)
        elif tag == 'tr':
            self.tables[-1].append([])
        elif tag in ('td', 'th'):
            self._cell = []
        elif tag == 'img':
            self.images.append(attrs)
        if tag == 'div' and attrs.get('id') == 'banner':
            self._in_banner = 1
        elif self._in_banner and tag == 'div':
            self._in_banner += 1

    def handle_endtag(self, tag):
        if tag in ('h1', 'h2') and self._heading is not None:
            self.headings.append(''.join(self._heading).strip())
            self._heading = None
        elif tag in ('td', 'th') and self._cell is not None:
            self.tables[-1][-1].append(''.join(self._cell).strip())
            self._cell = None
        elif tag == 'div' and self._in_banner:
            self._in_banner -= 1

    def handle_data(self, data):
        if self._heading is not None:
            self._heading.append(data)
        if self._cell is not None:
            self._cell.append(data)
        if self._in_banner:
            self.banner += data

    def table(self, section: str) -> list[list[str]]:
        """The first table under the heading whose id is ``section``."""
        return self.tables[self.table_sections.index(section)]
