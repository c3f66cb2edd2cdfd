"""The TUI's own widgets, rendered by Textual's pilot (no loop needed)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from textual.app import App, ComposeResult

from groundstation.config.load import load_vehicle
from groundstation.control import registry
from groundstation.control.schema import GainsError
from groundstation.tui.widgets.dialogs import gain_text, schema_of
from groundstation.tui.widgets.lineplot import BRAILLE_BASE, LinePlot, Series, _nice_step, _y_labels
from groundstation.tui.widgets.panels import bar


class PlotApp(App[None]):
    def compose(self) -> ComposeResult:
        yield LinePlot(
            [Series("depth", "green"), Series("ref", "yellow")],
            title="Depth",
            unit="m",
            window_s=10.0,
            invert_y=True,
            id="plot",
        )


def _braille_cells(text: str) -> int:
    return sum(1 for ch in text if BRAILLE_BASE < ord(ch) <= BRAILLE_BASE + 0xFF)


@pytest.mark.asyncio
async def test_line_plot_draws_each_series_and_labels_the_axes() -> None:
    app = PlotApp()
    async with app.run_test(size=(60, 16)) as pilot:
        plot = app.query_one(LinePlot)
        assert "waiting" in plot.render().plain
        for i in range(200):
            t = i * 0.05
            plot.push(t, (0.3 * (1 - math.exp(-t)), 0.3))
        await pilot.pause(0.3)  # the widget's own 10 Hz timer redraws
        assert plot.redraws >= 1
        text = plot.render().plain
        assert _braille_cells(text) > 20
        assert "now" in text and "-10s" in text
        assert "+0.30" in text or "+0.3" in text
        assert "depth" in (plot.border_title or "") and "+0.300" in (plot.border_title or "")


@pytest.mark.asyncio
async def test_line_plot_keeps_only_the_window_and_resets_when_time_goes_back() -> None:
    app = PlotApp()
    async with app.run_test(size=(60, 16)):
        plot = app.query_one(LinePlot)
        for i in range(1000):
            plot.push(i * 0.1, (1.0, 2.0))
        assert plot.sample_count <= 10.0 * 1.05 / 0.1 + 2
        plot.push(0.0, (1.0, 2.0))  # the loop restarted
        assert plot.sample_count == 1


def test_nan_samples_leave_gaps_not_errors() -> None:
    plot = LinePlot([Series("a", "red")], window_s=5.0)
    plot.push(0.0, (math.nan,))
    plot.push(0.1, (1.0,))
    assert plot.last_values() == (1.0,)


@pytest.mark.parametrize("raw,step", [(0.013, 0.01), (0.1, 0.1), (0.26, 0.2), (4.0, 5.0), (8.0, 10.0)])
def test_nice_steps_are_one_two_five(raw: float, step: float) -> None:
    assert _nice_step(raw) == pytest.approx(step)


def test_y_labels_include_zero_for_a_symmetric_range() -> None:
    labels = _y_labels(-0.011, 0.011, 9, invert_y=False)
    assert "0" in labels.values()
    top_row = min(labels)
    assert labels[top_row].startswith("+")  # larger values on top when not inverted


def test_y_labels_inverted_put_small_values_on_top() -> None:
    labels = _y_labels(0.0, 0.3, 12, invert_y=True)
    rows = sorted(labels)
    assert float(labels[rows[0]]) < float(labels[rows[-1]])


@pytest.mark.parametrize("value", [-1.0, -0.5, -0.01, 0.0, 0.3, 1.0, 2.0, math.nan])
def test_thruster_bar_is_centred_and_fixed_width(value: float) -> None:
    text = bar(value, 21).plain
    assert len(text) == 21 and text[10] == "│"
    filled_left, filled_right = text[:10].strip(), text[11:].strip()
    if not math.isfinite(value) or value == 0:
        assert not filled_left and not filled_right
    elif value < 0:
        assert filled_left and not filled_right
    else:
        assert filled_right and not filled_left
    if value >= 1.0:
        assert text[11:] == "█" * 10


def test_gain_form_reads_the_registry_schema_and_parses_typed_values() -> None:
    shown = registry.make_controller("rpd", load_vehicle("leonard"), None, "z,yaw").gains()
    schema = {g.name: g for g in schema_of("rpd", shown)}
    assert set(schema) == set(shown) and "kp_yaw_nm_rad" in schema and "kp_x_n_m" not in schema
    assert schema["kp_n_m"].unit == "N/m" and schema["kp_n_m"].parse("80") == 80.0
    assert schema["bumpless"].parse("false") is False and schema["scheme"].parse("implicit") == "implicit"
    for bad in ("nan", "inf", "x", "-1", ""):
        with pytest.raises(GainsError, match="kp_n_m"):
            schema["kp_n_m"].parse(bad)
    assert schema["k_hat_max"].parse("inf") == math.inf
    assert gain_text(schema["k_hat_max"], None) == "inf"  # the status JSON carries inf as null
    assert gain_text(schema["bumpless"], True) == "true" and gain_text(schema["kp_n_m"], 66.76) == "66.76"
    assert [g.name for g in schema_of("lqr", {"a": 1.0})] == ["a"]  # unknown controller: plain numbers


def test_to_content_builds_what_textual_would_from_the_same_text() -> None:
    from rich.text import Text
    from textual.content import Content

    from groundstation.tui.widgets.content import to_content

    text = Text("state ", style="bold")
    text.append("ARMED", style="bold black on green3")
    text.append(" 12 µs", style="grey62")
    ours, textuals = to_content(text), Content.from_rich_text(text)
    assert ours.plain == textuals.plain
    assert [(s.start, s.end) for s in ours.spans] == [(s.start, s.end) for s in textuals.spans]
    assert ours.spans[1:] == textuals.spans[1:]  # the spans' styles, converted once and shared
    assert to_content(text).spans[2].style is ours.spans[2].style


class OneSeriesApp(App[None]):
    def compose(self) -> ComposeResult:
        yield LinePlot([Series("a", "green")], window_s=10.0, redraw_hz=None, id="plot")


@pytest.mark.asyncio
async def test_line_plot_bins_draw_a_flat_line_with_a_gap_where_the_values_were_nan() -> None:
    app = OneSeriesApp()
    async with app.run_test(size=(60, 12)):
        plot = app.query_one(LinePlot)
        for i in range(201):  # 20 Hz for 10 s; NaN from 4 s to 6 s
            t = i * 0.05
            plot.push(t, (math.nan if 4.0 <= t < 6.0 else 1.0,))
        plot.redraw_if_dirty()
        rows = [line[8:] for line in plot.render().plain.splitlines()[:-1]]  # past the y-axis gutter
        drawn = [r for r in rows if _braille_cells(r) > 0]
        assert len(drawn) == 1  # one flat line on one row
        cells = drawn[0]
        width = len(cells.rstrip())
        filled = [BRAILLE_BASE < ord(ch) <= BRAILLE_BASE + 0xFF for ch in cells[:width]]
        assert all(filled[: int(width * 0.35)]) and all(filled[int(width * 0.65) :])  # 0-3.5 s and 6.5-10 s
        assert not any(filled[int(width * 0.45) : int(width * 0.55)])  # nothing across the NaN stretch


_STYLES = ["bold", "grey62", "bold black on green3", "italic", "red3", "reverse", "dim"]


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.sampled_from(["ab", "c", "\n", "xyz ", "µs", "—"]), min_size=1, max_size=12),
    st.lists(st.tuples(st.integers(0, 30), st.integers(0, 30), st.sampled_from(_STYLES)), max_size=8),
    st.sampled_from([None, "bold", "grey62"]),
    st.integers(3, 40),
)
def test_to_strips_cells_match_richs_own_rendering_of_the_text(
    words: list[str], spans: list[tuple[int, int, str]], style: str | None, width: int
) -> None:
    """Overlapping spans (a later one over an earlier one), the text's own style, several lines, each line
    cropped or padded to the width."""
    from rich.console import Console
    from rich.segment import Segment
    from rich.text import Text

    from groundstation.tui.widgets.content import to_strips

    text = Text("".join(words), style=style or "", no_wrap=True, overflow="crop")
    for a, b, sp in spans:
        text.stylize(sp, min(a, b), max(a, b))
    console = Console(width=width, color_system="truecolor", legacy_windows=False)
    lines = [line for line in console.render_lines(text, console.options.update(width=width), pad=True)]

    def cells(segments: list[Segment]) -> list[tuple[str, object]]:
        return [(ch, seg.style or None) for seg in segments if not seg.control for ch in seg.text]

    ours = to_strips(text, console, width)
    assert len(ours) == len(lines)
    for strip, line in zip(ours, lines):
        assert cells(list(strip)) == cells(line)


@pytest.mark.asyncio
async def test_a_resized_plot_draws_rows_of_its_new_width_and_repaints_only_changed_rows_after() -> None:
    from tests.tui.conftest import until

    app = PlotApp()
    async with app.run_test(size=(60, 16)) as pilot:
        plot = app.query_one(LinePlot)
        for i in range(100):
            plot.push(i * 0.05, (0.3, 0.3))
        await until(pilot, lambda: plot.redraws >= 1, what="the first redraw")
        assert plot.render_line(0).cell_length == plot.content_size.width
        await pilot.resize_terminal(90, 20)
        await until(pilot, lambda: plot.content_size.width > 60, what="the new layout")
        # rebuilt for the new size once the widget has its Resize event (no new sample needed)
        await until(
            pilot, lambda: plot.render_line(0).cell_length == plot.content_size.width, what="rows of the new width"
        )
        redraws = plot.redraws
        plot.push(5.0, (0.3, 0.3))  # the same value: at most the last column's row changes
        await until(pilot, lambda: plot.redraws > redraws, what="the redraw of the new sample")
        assert plot.repainted_lines <= 2, plot.repainted_lines


def test_the_state_panel_shows_the_whole_of_what_a_waiting_arm_request_waits_for() -> None:
    from groundstation.tui.widgets.panels import StatePanel

    reason = (
        "arming: waiting for the vehicle's vertical speed (+3.7 cm/s off the depth sensor, "
        "at most 0.5: its EKF is converging)"
    )
    from groundstation.client.status import LoopStatus

    status = LoopStatus.of({"state": "DISARMED", "reason": reason, "controller": "rpd"})
    text = StatePanel().format(status, 40)
    lines = text.plain.split("\n")
    assert lines[0].strip() == "DISARMED" and all(len(line) <= 40 for line in lines)
    assert " ".join(lines[1:-2]) == reason  # wrapped, not cut
