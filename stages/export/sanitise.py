"""User strings made safe for each output format (issue 17, item 11).

Row and tree names come from the grower's layout file, so they may hold anything. Two formats need care:

- XML (KML, the QGIS project): XML 1.0 cannot carry most C0 control characters (``\\x00``-``\\x08``,
  ``\\x0b``, ``\\x0c``, ``\\x0e``-``\\x1f``), lone surrogates or U+FFFE/U+FFFF, even escaped; ElementTree
  writes them anyway and the file is no longer well-formed. :func:`xml_text` replaces each with U+FFFD.
- CSV opened in a spreadsheet: a cell starting with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return is
  read as a formula (``=HYPERLINK(...)``). :func:`csv_text` prefixes such a text cell with an apostrophe
  (the OWASP rule), which spreadsheets show as text. Numbers are written by the exporters themselves and
  never pass through here, so a negative number stays a number.
"""

from __future__ import annotations

import re

REPLACEMENT = "\ufffd"
"""what an XML-illegal character becomes"""

_XML_ILLEGAL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")
_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def xml_text(value: object) -> str:
    """``value`` as text that XML 1.0 can hold: illegal characters replaced by U+FFFD (escaping is ElementTree's)."""
    return _XML_ILLEGAL.sub(REPLACEMENT, str(value))


def csv_text(value: object) -> str:
    """``value`` as a CSV text cell no spreadsheet runs as a formula: a leading ``= + - @ TAB CR`` gets an apostrophe.

    Control characters other than tab, CR and LF are dropped too (they corrupt terminals and some readers).
    """
    s = re.sub("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]", "", str(value))
    return "'" + s if s.startswith(_FORMULA_START) else s
