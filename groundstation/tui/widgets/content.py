"""Rich ``Text`` to Textual ``Content`` with the styles parsed once, not once per span per frame.

The widgets build ``rich.text.Text`` (simple, testable); Textual turns each one
into ``Content`` when it paints, looking every span's style string up in the
console's theme stack and building a new Textual ``Style`` from it: measured
with py-spy, a third of the TUI's CPU. Our styles are a handful of
fixed strings ("grey62", "bold green3", ...), so ``to_content`` converts them
through a cache: the same ``Content``, built with shared style objects.

The widgets draw through Textual's line API: ``to_strips`` makes one ``Strip`` per
line (cached per line: ``strip_of``), and ``repaint_changed_lines`` /
``set_border_title`` mark dirty only the lines (and the title row) that changed
since the last frame, so Textual's compositor re-renders those alone.
"""

from __future__ import annotations

from typing import Any

from rich.segment import Segment
from rich.style import Style as RichStyle
from rich.text import Text
from textual._context import active_app
from textual.content import Content, Span
from textual.geometry import Region
from textual.strip import Strip
from textual.style import Style
from textual.widget import Widget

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

    Measured with the bench's TUI cell, Textual's general path (``render`` -> ``Content``
    -> ``Visual.to_strips``) and Rich's ``Text.render`` (a style stack per character run) were most
    of the TUI's CPU; our texts are a few dozen spans with a handful of fixed styles, so they become
    segments directly, with each combination of styles built once."""
    base = base or RichStyle.null()
    plain, spans = text.plain, [sp for sp in text.spans if sp.end > sp.start]
    under = _rich_style(text.style, base, console) if text.style else base
    # Rich's rule: a later span's style goes over an earlier one's where they overlap. One sweep over
    # the cut points keeps the spans covering each piece (in their order), not a scan of all spans.
    cuts = sorted({0, len(plain), *(sp.start for sp in spans), *(sp.end for sp in spans)})
    starts: dict[int, list[int]] = {}
    for i, sp in enumerate(spans):
        starts.setdefault(sp.start, []).append(i)
    active: list[int] = []
    lines: list[list[Segment]] = [[]]
    for a, b in zip(cuts, cuts[1:]):
        if b > len(plain):
            break
        if active:
            active = [i for i in active if spans[i].end > a]
        if a in starts:
            active = sorted(active + starts[a])
        style = under
        for i in active:
            style = _rich_style(spans[i].style, style, console)
        for k, part in enumerate(plain[a:b].split("\n")):
            if k:
                lines.append([])
            if part:
                lines[-1].append(Segment(part, style))
    return _crop_lines(lines, width, text.overflow == "ellipsis", base)


_strip_cache: dict[tuple[Any, ...], Strip] = {}


def strip_of(segments: list[Segment], cell_length: int | None = None) -> Strip:
    """The ``Strip`` of these segments: the same object for the same segments while cached, so an
    unchanged line costs no new strip (each builds two caches of its own) and compares by identity
    in ``repaint_changed_lines``. ``cell_length``: the segments' width when the caller knows it
    (measuring braille costs Rich a lookup per character)."""
    key = tuple(segments)
    strip = _strip_cache.get(key)
    if strip is None:
        if len(_strip_cache) >= CACHE_MAX:
            _strip_cache.clear()
        strip = _strip_cache[key] = Strip(segments, cell_length)
    return strip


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


def _crop_lines(lines: list[list[Segment]], width: int, ellipsis: bool, pad: RichStyle) -> list[Strip]:
    """Each line as a strip of exactly ``width`` cells: cropped (with an ellipsis if asked), or padded
    with ``pad``'s blank, so Textual keeps the strip as it is instead of building a padded copy."""
    strips: list[Strip] = []
    for segments in lines:
        key = (width, ellipsis, pad, *segments)
        strip = _strip_cache.get(key)
        if strip is None:
            strip = Strip(segments)
            length = strip.cell_length
            if length > width:
                if ellipsis and width > 1:
                    strip = Strip.join([strip.crop(0, width - 1), Strip([Segment("…", segments[-1].style)])])
                else:
                    strip = strip.crop(0, width)
            elif length < width:
                strip = Strip([*segments, Segment(" " * (width - length), pad)], width)
            if len(_strip_cache) >= CACHE_MAX:
                _strip_cache.clear()
            _strip_cache[key] = strip
        strips.append(strip)
    return strips


def repaint_changed_lines(widget: Widget, old: list[Strip] | None, new: list[Strip]) -> int:
    """Mark dirty only the content lines of ``widget`` whose strip changed from ``old`` to ``new``;
    the number of lines marked.

    ``Widget.refresh()`` marks every line of a widget dirty, and the compositor then re-renders
    each one through the widget's style cache (borders, padding, colour filters): measured with
    py-spy in the bench's TUI cell, two thirds of the TUI's CPU. Most rows of a plot
    (empty ones) and of a panel (labels) are the same from one frame to the next. With no
    ``old`` or a different line count, the whole widget is refreshed.
    """
    if old is None or len(old) != len(new):
        widget.refresh()
        return len(new)
    width = widget.content_size.width
    regions, start = [], None
    for y, (was, now) in enumerate([*zip(old, new), (None, None)]):
        same = was is None or was is now or was == now
        if not same and start is None:
            start = y
        elif same and start is not None:
            regions.append(Region(0, start, width, y - start))
            start = None
    if regions:
        widget.refresh(*regions)  # one call: one dirty-mark and one idle check for the widget
    return sum(r.height for r in regions)


class ChangedLines:
    """Mixin of a ``Widget`` that draws through ``render_line`` from a list of strips kept in
    ``_strips`` (the lines on screen): ``show_strips`` puts new ones on screen, repainting only the
    lines that changed; a resize or a style change (theme, class) drops them, and the widget is
    repainted whole from freshly built ones (``render_line`` builds them when ``_strips`` is None)."""

    _strips: list[Strip] | None = None

    def show_strips(self, new: list[Strip]) -> int:
        """Put ``new`` on screen; the number of lines marked dirty (``repaint_changed_lines``)."""
        old, self._strips = self._strips, new
        return repaint_changed_lines(self, old, new)  # type: ignore[arg-type]

    def on_resize(self) -> None:
        self._strips = None
        self.refresh()  # type: ignore[attr-defined]

    def notify_style_update(self) -> None:
        super().notify_style_update()  # type: ignore[misc]
        self._strips = None
        self.refresh()  # type: ignore[attr-defined]


def set_border_title(widget: Widget, title: Text) -> None:
    """Set ``widget``'s border title, repainting only its top border row.

    Textual's ``border_title`` setter refreshes the whole widget; a plot whose title carries the
    newest values would then repaint every row each frame. Where the widget is mounted and the
    installed Textual keeps the title where this function expects it, the title is stored the
    way the setter stores it and only the border row is marked dirty; otherwise the setter is used.
    """
    if not widget.is_mounted or getattr(widget, "_border_title", None) is None:
        widget.border_title = title
        return
    widget._border_title = widget.render_str(to_content(title)).expand_tabs(4).split()[0]
    offset = widget.content_offset
    widget.refresh(Region(-offset.x, -offset.y, widget.outer_size.width, 1))
