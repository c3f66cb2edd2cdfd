"""Rich ``Text`` to Textual ``Content`` with the styles parsed once, not once per span per frame.

The widgets build ``rich.text.Text`` (simple, testable); Textual turns each one
into ``Content`` when it paints, looking every span's style string up in the
console's theme stack and building a new Textual ``Style`` from it: measured
with py-spy, a third of the TUI's CPU (issue 14). Our styles are a handful of
fixed strings ("grey62", "bold green3", ...), so ``to_content`` converts them
through a cache: the same ``Content``, built with shared style objects.
"""

from __future__ import annotations

from typing import Any

from rich.style import Style as RichStyle
from rich.text import Text
from textual._context import active_app
from textual.content import Content, Span
from textual.style import Style

CACHE_MAX = 1024
_cache: dict[tuple[Any, int], tuple[Style, Any]] = {}


def _style_of(style: str | RichStyle, theme: Any) -> Style:
    """The Textual style of a Rich style (string or object) under the app's ANSI ``theme``, cached."""
    key = (style, id(theme))
    hit = _cache.get(key)
    if hit is not None and hit[1] is theme:
        return hit[0]
    converted = Style.from_rich_style(RichStyle.parse(style) if isinstance(style, str) else style, theme)
    if len(_cache) >= CACHE_MAX:
        _cache.clear()
    _cache[key] = (converted, theme)  # the theme is kept so its id is not reused while cached
    return converted


def to_content(text: Text) -> Content:
    """``text`` as Textual ``Content`` (its spans' styles from the cache; the text's own style under them),
    as ``Content.from_rich_text`` would build it in the running app."""
    try:
        theme = active_app.get().ansi_theme
    except LookupError:
        theme = None
    spans = [Span(start, end, _style_of(style, theme)) for start, end, style in text.spans]
    content = Content(text.plain, spans)
    if text.style:
        content = content.stylize_before(_style_of(text.style, theme))
    return content
