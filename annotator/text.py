"""Text from the dataset and the address shown as it is written.

Streamlit reads every message, caption and label as Markdown (with emoji shortcodes,
``:red[...]`` colours and ``$...$`` LaTeX), and plotly reads a figure's titles and
labels as a little HTML. A name such as ``**Eve** [link](http://evil)`` in a URL, or a
comment in a revision, must read literally wherever it is shown: each such piece of text
goes through :func:`plain` (Markdown) or :func:`plain_html` (HTML, plotly) on its way in.
"""

from __future__ import annotations

import html
import re

# Characters with a meaning anywhere in a line: escapes, code, emphasis, strikethrough, links and images, HTML and
# entities, LaTeX, table cells, e-mail autolinks. An '_' between two letters or digits is left as it is (CommonMark
# never reads it as emphasis, and ids are full of them), as is a ':' before a space; any other ':' is escaped, which
# keeps it from opening a directive (":red[...]") and breaks the "http://" of an autolink, as an escaped "." does
# "www.".
_INLINE = re.compile(r"[\\`*~\[\]<>&$|@]|(?<![^\W_])_|_(?![^\W_])|:(?=\S)|(?<=[Ww]{3})\.")
# Characters with a meaning at the start of a line: headings, quotes, lists, setext underlines, numbered lists.
_LINE_START = re.compile(r"^( {0,3})([#>+=-]|\d+(?=[.)]))", re.M)
# remark-emoji reads ":name:" in the text after escapes are resolved: a word joiner (zero width) after the colon.
_SHORTCODE = re.compile(r"(\\:)(?=[\w+-]+\\?:)")


def plain(text: object) -> str:
    """``text`` (any value, as ``str``) escaped for Streamlit's Markdown, so it renders character for character."""
    s = _INLINE.sub(lambda m: "\\" + m.group(0), str(text))
    s = _LINE_START.sub(lambda m: m.group(1) + (m.group(2) + "\\" if m.group(2)[0].isdigit() else "\\" + m.group(2)), s)
    return _SHORTCODE.sub("\\1\u2060", s)


def plain_html(text: object) -> str:
    """``text`` escaped for HTML and for plotly's text (titles, bar labels): tags and entities read literally."""
    return html.escape(str(text), quote=True)


def plain_code(text: object) -> str:
    """``text`` as Markdown inline code (literal inside, no escapes needed), fenced by more backticks than it holds."""
    s = str(text)
    fence = "`" * (1 + max((len(run) for run in re.findall(r"`+", s)), default=0))
    pad = " " if s.startswith("`") or s.endswith("`") else ""
    return f"{fence}{pad}{s}{pad}{fence}"
