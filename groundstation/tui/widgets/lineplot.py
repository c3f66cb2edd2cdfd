"""A scrolling multi-series line plot drawn with braille dots (2 x 4 per cell).

No plotting dependency: each series is rasterised onto a dot grid, consecutive
samples joined by straight segments, the y axis autoscaled over the visible
window with labelled ticks, and the x axis labelled in seconds before "now".
The widget redraws only when new data arrived, on its own throttled timer
(``redraw_hz``, ~10 Hz) or, with ``redraw_hz=None``, when its owner calls
``redraw_if_dirty`` (the app's one frame clock), so a 20-100 Hz feed costs one
render per frame at most.
"""

from __future__ import annotations

import math
from collections import deque
from itertools import groupby
from collections.abc import Sequence
from dataclasses import dataclass

from rich.style import Style
from rich.text import Text
from textual.content import Content
from textual.timer import Timer
from textual.widget import Widget

from groundstation.tui.widgets.content import to_content

BRAILLE_BASE = 0x2800
# dot bit for (column 0..1, row 0..3) inside one braille cell
_DOT_BITS = ((0x01, 0x02, 0x04, 0x40), (0x08, 0x10, 0x20, 0x80))
GUTTER = 8  # y-axis label width, characters


@dataclass(frozen=True, slots=True)
class Series:
    """One plotted signal: its legend label and colour (any Rich colour)."""

    label: str
    color: str


class LinePlot(Widget):
    """Scrolling line plot of several series sharing one time axis.

    Args:
        series: the signals, in priority order (the first wins a shared cell).
        window_s: width of the visible time window, s.
        min_span: smallest y range shown (keeps noise from filling the plot).
        invert_y: larger values lower on screen (depth, positive down).
        zero_line: draw a dim line at y = 0 when it is in range.
        redraw_hz: redraw rate while data keeps arriving; None: no timer of its own, the owner
            calls ``redraw_if_dirty`` once per frame.
    """

    DEFAULT_CSS = "LinePlot { height: 1fr; min-height: 4; }"

    def __init__(self, series: Sequence[Series], *, title: str = "", unit: str = "",
                 window_s: float = 60.0, min_span: float = 0.1, invert_y: bool = False,
                 zero_line: bool = False, redraw_hz: float | None = 10.0, value_format: str = "+.3f",
                 id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.series = tuple(series)
        self.title = title
        self.unit = unit
        self.value_format = value_format
        self.window_s = window_s
        self.min_span = min_span
        self.invert_y = invert_y
        self.zero_line = zero_line
        self._redraw_period_s = 1.0 / redraw_hz if redraw_hz else None
        self._samples: deque[tuple[float, tuple[float, ...]]] = deque()
        self._dirty = False
        self._timer: Timer | None = None
        self.redraws = 0

    def on_mount(self) -> None:
        if self._redraw_period_s is not None:
            self._timer = self.set_interval(self._redraw_period_s, self.redraw_if_dirty)
        self._update_title()

    def _update_title(self) -> None:
        """Title, legend and the newest value of each series, e.g. ``Depth ● depth +0.300 m``."""
        last = self.last_values() or ()
        title = Text(self.title, style="bold")
        for i, s in enumerate(self.series):
            value = last[i] if i < len(last) and math.isfinite(last[i]) else None
            title.append("  ● ", style=f"bold {s.color}")
            title.append(f"{s.label} ")
            title.append("—" if value is None else format(value, self.value_format), style="bold")
        if self.unit:
            title.append(f" {self.unit}")
        self.border_title = title

    # ---- data ------------------------------------------------------------------

    def push(self, t_s: float, values: Sequence[float]) -> None:
        """Append one sample (time in s, one value per series; NaN leaves a gap)."""
        if self._samples and t_s < self._samples[-1][0]:
            self._samples.clear()  # the loop restarted: its clock went back
        self._samples.append((t_s, tuple(float(v) for v in values)))
        horizon = t_s - self.window_s * 1.05
        while self._samples and self._samples[0][0] < horizon:
            self._samples.popleft()
        self._dirty = True

    def clear(self) -> None:
        """Forget all samples."""
        self._samples.clear()
        self._dirty = True

    @property
    def sample_count(self) -> int:
        """Samples currently held (the visible window plus a little)."""
        return len(self._samples)

    def last_values(self) -> tuple[float, ...] | None:
        """The newest sample's values, or None."""
        return self._samples[-1][1] if self._samples else None

    def redraw_if_dirty(self) -> None:
        """Redraw if a sample arrived since the last redraw (one frame)."""
        if self._dirty:
            self._dirty = False
            self.redraws += 1
            self._update_title()
            self.refresh()

    # ---- drawing ---------------------------------------------------------------

    def render(self) -> Content:
        return to_content(self.render_text())

    def render_text(self) -> Text:
        """The plot as Rich text, sized to the widget."""
        width, height = self.content_size.width, self.content_size.height
        plot_w, plot_h = width - GUTTER, height - 1
        if plot_w < 4 or plot_h < 1:
            return Text("")
        if not self._samples:
            return Text("waiting for data…", style="dim")
        t_end = self._samples[-1][0]
        lo, hi = self._y_range(t_end)
        canvas = _Canvas(plot_w, plot_h, len(self.series) + 1)
        self._rasterise(canvas, t_end, lo, hi)
        return self._to_text(canvas, lo, hi, plot_w)

    def _y_range(self, t_end: float) -> tuple[float, float]:
        t0 = t_end - self.window_s
        vals = [v for t, vs in self._samples if t >= t0 for v in vs if math.isfinite(v)]
        if not vals:
            return -self.min_span / 2, self.min_span / 2
        lo, hi = min(vals), max(vals)
        span = max(hi - lo, self.min_span)
        mid = (hi + lo) / 2
        return mid - span * 0.55, mid + span * 0.55

    def _rasterise(self, canvas: _Canvas, t_end: float, lo: float, hi: float) -> None:
        t0 = t_end - self.window_s
        dots_w, dots_h = canvas.width * 2, canvas.height * 4

        def to_dot(t: float, v: float) -> tuple[float, float]:
            x = (t - t0) / self.window_s * (dots_w - 1)
            frac = (v - lo) / (hi - lo)
            y = frac * (dots_h - 1) if self.invert_y else (1.0 - frac) * (dots_h - 1)
            return x, y

        if self.zero_line and lo < 0.0 < hi:
            _, y0 = to_dot(t0, 0.0)
            for x in range(0, dots_w, 2):
                canvas.dot(x, round(y0), len(self.series))
        for layer in reversed(range(len(self.series))):
            prev: tuple[float, float] | None = None
            for t, vs in self._samples:
                v = vs[layer] if layer < len(vs) else math.nan
                if t < t0 - self.window_s * 0.05 or not math.isfinite(v):
                    prev = None
                    continue
                point = to_dot(t, v)
                canvas.segment(prev or point, point, layer)
                prev = point

    def _to_text(self, canvas: _Canvas, lo: float, hi: float, plot_w: int) -> Text:
        styles = [Style(color=s.color) for s in self.series] + [Style(color="grey37")]
        labels = _y_labels(lo, hi, canvas.height, self.invert_y)
        out = Text(no_wrap=True, overflow="crop")
        for row in range(canvas.height):
            out.append(labels.get(row, "").rjust(GUTTER - 1)[: GUTTER - 1] + "┤" if row in labels
                       else " " * (GUTTER - 1) + "│", style="grey62")
            for layer, run in groupby(canvas.row(row), key=lambda cell: cell[1]):
                chars = "".join(char for char, _ in run)
                if layer < 0:
                    out.append(" " * len(chars))
                else:
                    out.append(chars, style=styles[layer])
            out.append("\n")
        out.append(" " * (GUTTER - 1) + "└", style="grey62")
        out.append(_x_axis(plot_w, self.window_s), style="grey62")
        return out


class _Canvas:
    """A braille dot grid; each cell remembers the highest-priority layer drawn in it."""

    def __init__(self, width: int, height: int, layers: int) -> None:
        self.width, self.height = width, height
        self._bits = [[0] * width for _ in range(height)]
        self._layer = [[layers] * width for _ in range(height)]

    def dot(self, x: int, y: int, layer: int) -> None:
        if not (0 <= x < self.width * 2 and 0 <= y < self.height * 4):
            return
        cx, cy = x // 2, y // 4
        self._bits[cy][cx] |= _DOT_BITS[x % 2][y % 4]
        self._layer[cy][cx] = min(self._layer[cy][cx], layer)

    def segment(self, a: tuple[float, float], b: tuple[float, float], layer: int) -> None:
        steps = max(1, int(max(abs(b[0] - a[0]), abs(b[1] - a[1]))))
        for i in range(steps + 1):
            f = i / steps
            self.dot(round(a[0] + (b[0] - a[0]) * f), round(a[1] + (b[1] - a[1]) * f), layer)

    def row(self, y: int) -> list[tuple[str, int]]:
        """(character, layer) per cell; layer -1 for an empty cell."""
        return [(chr(BRAILLE_BASE + bits), layer if bits else -1)
                for bits, layer in zip(self._bits[y], self._layer[y])]


def _y_labels(lo: float, hi: float, rows: int, invert_y: bool) -> dict[int, str]:
    """Tick labels at round values (1-2-5 steps), keyed by the cell row they fall on."""
    step = _nice_step((hi - lo) / max(1, min(4, rows // 3)))
    decimals = max(0, -math.floor(math.log10(step)))
    labels: dict[int, str] = {}
    k = math.ceil(lo / step)
    while k * step <= hi:
        value = k * step
        frac = (value - lo) / (hi - lo)
        dot = frac * (rows * 4 - 1) if invert_y else (1.0 - frac) * (rows * 4 - 1)
        labels.setdefault(int(dot) // 4, f"{value + 0.0:+.{decimals}f}" if k else "0")
        k += 1
    return labels


def _nice_step(raw: float) -> float:
    """The 1-2-5 step nearest to ``raw`` (1.4 -> 1, 3 -> 2, 7 -> 5, 8 -> 10)."""
    if not raw > 0 or not math.isfinite(raw):
        return 1.0
    exponent = math.floor(math.log10(raw))
    fraction = raw / 10 ** exponent
    nice = 1.0 if fraction < 1.5 else 2.0 if fraction < 3.5 else 5.0 if fraction < 7.5 else 10.0
    return nice * 10 ** exponent


def _x_axis(width: int, window_s: float) -> str:
    """A bottom axis like ``-60s ──── -30s ──── now``."""
    axis = ["─"] * width
    marks = [(0, f"-{window_s:g}s"), (width // 2, f"-{window_s / 2:g}s"), (width - 3, "now")]
    for pos, label in marks:
        start = max(0, min(width - len(label), pos - (len(label) // 2 if pos not in (0, width - 3) else 0)))
        axis[start:start + len(label)] = label
    return "".join(axis[:width])
