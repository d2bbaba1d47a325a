"""A small XML reader for untrusted annotation files: no DTD, no entity declarations, no external entities.

Built on the stdlib expat binding, whose handlers let us refuse a DOCTYPE or an ENTITY declaration the moment the
parser meets it, so nothing is ever expanded (billion laughs, XXE). Every element keeps its 1-based line so
findings can point at it.
"""
from __future__ import annotations

import re
import xml.parsers.expat
from dataclasses import dataclass, field

# encodings expat reads by itself; anything else (GBK from Chinese annotation tools, ...) is decoded by Python
_EXPAT_ENCODINGS = {"utf-8", "utf8", "us-ascii", "ascii", "iso-8859-1", "latin-1", "latin1", "utf-16"}
_DECL = re.compile(rb"""^\s*<\?xml[^>]*?encoding\s*=\s*["']([A-Za-z0-9._-]+)["']""")


class XMLForbidden(Exception):
    """The document declares a DTD or entities; ``line`` is where."""

    def __init__(self, what: str, line: int):
        self.what, self.line = what, line
        super().__init__(f"{what} at line {line}")


class XMLMalformed(Exception):
    def __init__(self, message: str, line: int | None):
        self.message, self.line = message, line
        super().__init__(message)


@dataclass
class Node:
    tag: str
    attrib: dict
    line: int
    children: list["Node"] = field(default_factory=list)
    _text: list[str] = field(default_factory=list)

    @property
    def text(self) -> str | None:
        t = "".join(self._text).strip()
        return t or None

    def find(self, tag: str) -> "Node | None":
        return next((c for c in self.children if c.tag == tag), None)

    def findall(self, tag: str) -> list["Node"]:
        return [c for c in self.children if c.tag == tag]

    def findtext(self, tag: str) -> str | None:
        n = self.find(tag)
        return n.text if n is not None else None


def parse(data: bytes) -> Node:
    encoding = None
    m = _DECL.match(data[:256])
    if m and m.group(1).decode().lower() not in _EXPAT_ENCODINGS:
        try:
            data = data.decode(m.group(1).decode()).encode("utf-8")
        except (LookupError, UnicodeDecodeError) as e:
            raise XMLMalformed(f"cannot decode the file as its declared {m.group(1).decode()!r}: {e}", 1) from None
        encoding = "utf-8"  # overrides the declaration, which no longer describes the bytes
    p = xml.parsers.expat.ParserCreate(encoding)
    stack: list[Node] = []
    root: list[Node] = []

    def forbid(what):
        def handler(*_):
            raise XMLForbidden(what, p.CurrentLineNumber)
        return handler

    def start(tag, attrib):
        node = Node(tag, attrib, p.CurrentLineNumber)
        if stack:
            stack[-1].children.append(node)
        else:
            root.append(node)
        stack.append(node)

    def end(_tag):
        stack.pop()

    def chars(data):
        if stack:
            stack[-1]._text.append(data)

    p.StartDoctypeDeclHandler = forbid("a DOCTYPE (DTD) declaration")
    p.EntityDeclHandler = forbid("an ENTITY declaration")
    p.UnparsedEntityDeclHandler = forbid("an unparsed ENTITY declaration")
    p.ExternalEntityRefHandler = forbid("an external entity reference")
    p.SetParamEntityParsing(xml.parsers.expat.XML_PARAM_ENTITY_PARSING_NEVER)
    p.StartElementHandler = start
    p.EndElementHandler = end
    p.CharacterDataHandler = chars
    try:
        p.Parse(data, True)
    except xml.parsers.expat.ExpatError as e:
        raise XMLMalformed(xml.parsers.expat.ErrorString(e.code), e.lineno) from None
    if not root:
        raise XMLMalformed("no root element", None)
    return root[0]
