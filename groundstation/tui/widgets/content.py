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

from rich.segment import Segment
from rich.style import Style as RichStyle
from rich.text import Text
from textual._context import active_app
from textual.content import Content, Span
from textual.strip import Strip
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


def to_strips(text: Text, console: Any, width: int, base: RichStyle | None = None) -> list[Strip]:
    """``text`` as one ``Strip`` per line, ``width`` cells each, for a widget's ``render_line`` (Textual's
    line API), each span's style over ``base`` (the widget's own CSS colours) and over the spans
    before it, as Rich does; lines longer than ``width`` are cropped, with an ellipsis where the
    text asks for one.

    Measured with the bench's TUI cell (issue 14), Textual's general path (``render`` -> ``Content``
    -> ``Visual.to_strips``) and Rich's ``Text.render`` (a style stack per character run) were most
    of the TUI's CPU; our texts are a few dozen spans with a handful of fixed styles, so they become
    segments directly, with each combination of styles built once."""
    base = base or RichStyle.null()
    plain, spans = text.plain, [sp for sp in text.spans if sp.end > sp.start]
    under = _rich_style(text.style, base, console) if text.style else base
    # Rich's rule: a later span's style goes over an earlier one's where they overlap
    cuts = sorted({0, len(plain), *(sp.start for sp in spans), *(sp.end for sp in spans)})
    lines: list[list[Segment]] = [[]]
    for a, b in zip(cuts, cuts[1:]):
        if b > len(plain):
            break
        style = under
        for sp in spans:
            if sp.start <= a and sp.end >= b:
                style = _rich_style(sp.style, style, console)
        for k, part in enumerate(plain[a:b].split("\n")):
            if k:
                lines.append([])
            if part:
                lines[-1].append(Segment(part, style))
    return _crop_lines(lines, width, text.overflow == "ellipsis")


_rich_cache: dict[tuple[Any, RichStyle], RichStyle] = {}


def _rich_style(style: str | RichStyle, under: RichStyle, console: Any) -> RichStyle:
    """``under`` + the Rich style ``style`` (a string looked up as Rich does, or a Style), cached."""
    key = (style, under)
    hit = _rich_cache.get(key)
    if hit is None:
        if len(_rich_cache) >= CACHE_MAX:
            _rich_cache.clear()
        parsed = console.get_style(style, default=RichStyle.null()) if isinstance(style, str) else style
        hit = _rich_cache[key] = under + parsed
    return hit


def _crop_lines(lines: list[list[Segment]], width: int, ellipsis: bool) -> list[Strip]:
    strips: list[Strip] = []
    for segments in lines:
        strip = Strip(segments)
        if strip.cell_length > width:
            if ellipsis and width > 1:
                strip = Strip.join([strip.crop(0, width - 1), Strip([Segment("…", segments[-1].style)])])
            else:
                strip = strip.crop(0, width)
        strips.append(strip)
    return strips
