"""The ground-station TUI: watches one control loop over zenoh and sends operator commands.

Its own process; it only talks to the loop (``LoopClient``), never to the vehicle
link, so closing or killing it never disturbs control (docs/design.md §7). Status
arrives on zenoh threads and is queued (``_inbox``: a bounded deque, no wake-up of
the app per status); commands run in worker threads and every reply, ack or
refusal, is posted to the app and shown. The app owns one frame clock
(``refresh_hz``, default ``REFRESH_HZ``): each frame takes the queued statuses in
order (plots get every sample, events every change), then redraws the plots and
panels that got new data, all inside one ``batch_update``, so the compositor
paints once per frame, and only the lines that changed. Rendering is what the TUI spends its CPU
on, and the control loop shares the machine (``groundstation bench``'s
``tui`` figures).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from rich.text import Text
from textual import events, work
from textual.app import App, ComposeResult, SystemCommand
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import Footer, Header, RichLog, Static

from groundstation.client import LoopClient
from groundstation.client.status import LoopStatus
from groundstation.tui import keys
from groundstation.tui.messages import CommandResult, LoopPresence
from groundstation.tui.widgets.banners import AlarmBanner, LoopLostBanner
from groundstation.tui.widgets.dialogs import ConfirmScreen, GainsScreen
from groundstation.tui.widgets.lineplot import LinePlot, Series
from groundstation.tui.widgets.panels import ActuationPanel, HealthPanel, ObserverPanel, StatePanel
from groundstation.tui.widgets.pose import PosePanel, unwrap_deg

PAPER_TRAJECTORY = "paper"
DEFAULT_CONTROLLERS = ("pd", "rpd")
DEFAULT_AXIS_SETS = ("z", "z,yaw", "z,roll,pitch,yaw", "all")
HEADING_STEP_DEG = 5.0
PILOT_LEVEL = 0.5
"""Stick deflection of one pilot key press (of 1)."""
REFRESH_HZ = 4.0
"""Default redraw rate of the plots and panels, frames per second. A 60 s plot window is ~220 braille
dots wide (0.27 s a dot), so a faster frame moves nothing the eye can read; each frame costs CPU the
control loop may need."""
PLOT_EVERY = 2
"""The plots redraw every this many frames (2 Hz at ``REFRESH_HZ``): a plot moves by whole characters,
one every 0.55 s for a 60 s window on 110 columns, so each of its redraws shows one move; the panels'
numbers redraw every frame."""
INBOX_MAX = 256
"""Statuses queued between two frames at most (12 s of the 20 Hz feed); the oldest go if the app stalls."""
NO_STATUS = LoopStatus.of({})
"""What the keys act on before the first status (no controllers, axes or gains listed)."""
PILOT_TIMEOUT_S = 0.6
"""Dead-man timeout of a key press: the loop zeroes the stick unless the key repeats within it."""


class GroundStationApp(App[int]):
    """Operator console of one control loop.

    Args:
        client: an open (or openable) ``LoopClient``; the caller closes it. Or:
        client_factory: builds the client; the app opens it in a thread and closes it on exit.
        nudge_step_m: set-point change per nudge key press, m.
        window_s: width of the scrolling plots, s.
        refresh_hz: redraw rate of the plots and panels (frames per second).
        target: how to name the loop in banners (default: from the client).
    """

    CSS_PATH = "app.tcss"
    TITLE = "RPD ground station"
    BINDINGS = keys.BINDINGS
    HORIZONTAL_BREAKPOINTS = [(0, "-narrow"), (100, "-wide")]
    VERTICAL_BREAKPOINTS = [(0, "-short"), (32, "-tall")]

    def __init__(
        self,
        client: LoopClient | None = None,
        *,
        client_factory: Callable[[], LoopClient] | None = None,
        nudge_step_m: float = 0.05,
        window_s: float = 60.0,
        target: str | None = None,
        refresh_hz: float = REFRESH_HZ,
    ) -> None:
        super().__init__()
        self.refresh_hz = refresh_hz
        self.frames = 0
        self._target_label = target
        if (client is None) == (client_factory is None):
            raise ValueError("give exactly one of client or client_factory")
        self.client: LoopClient | None = client
        self._client_factory = client_factory
        self.nudge_step_m = nudge_step_m
        self.window_s = window_s
        self.status: LoopStatus | None = None
        self._inbox: deque[LoopStatus] = deque(maxlen=INBOX_MAX)  # appended on zenoh's threads
        self._newest: LoopStatus | None = None  # the newest status received (maybe not drawn yet)
        self.results: list[CommandResult] = []
        self.footer: Footer | None = None
        self._lifecycle = threading.Lock()
        self._detached = False
        self._detach_event = threading.Event()
        self.sub_title = "connecting…"

    # ---- layout ----------------------------------------------------------------

    def compose(self) -> ComposeResult:
        yield Header()
        yield LoopLostBanner(self._target(), check_hz=None, id="lost")  # checked each frame
        yield AlarmBanner(keys.ACK_KEY, id="alarm")
        with Horizontal(id="main"):
            with Vertical(id="plots"):
                yield LinePlot(
                    [Series("depth", "green3"), Series("ref", "gold1")],
                    title="Depth",
                    unit="m",
                    window_s=self.window_s,
                    min_span=0.1,
                    invert_y=True,
                    id="depth-plot",
                    redraw_hz=None,
                )
                yield LinePlot(
                    [Series("heading", "deep_sky_blue1"), Series("ref", "gold1")],
                    title="Heading",
                    unit="°",
                    window_s=self.window_s,
                    min_span=10.0,
                    value_format="+.1f",
                    id="heading-plot",
                    redraw_hz=None,
                )
                yield LinePlot(
                    [Series("error", "orange_red1")],
                    title="Tracking error",
                    unit="m",
                    window_s=self.window_s,
                    min_span=0.01,
                    zero_line=True,
                    id="error-plot",
                    redraw_hz=None,
                )
            with Vertical(id="side"):
                yield StatePanel(redraw_hz=None, id="state")
                yield ActuationPanel(redraw_hz=None, id="actuation")
                yield ObserverPanel(redraw_hz=None, id="observer")
                yield PosePanel(redraw_hz=None, id="pose")
                yield RichLog(max_lines=200, wrap=False, markup=False, id="events")
        yield HealthPanel(redraw_hz=None, id="health")
        yield Static(
            f"[dim]ready — {keys.ARM_KEY} arms, {keys.ESTOP_KEY} is E-STOP, ctrl+p lists every command[/]", id="cmdline"
        )
        yield Footer()

    def _target(self) -> str:
        client = self.client
        if client is None:
            return self._target_label or "(starting)"
        return f"{client.vehicle_id} via {', '.join(client.connect) or 'listen'}"

    def on_mount(self) -> None:
        self.lost_banner = self.query_one(LoopLostBanner)
        self.alarm_banner = self.query_one(AlarmBanner)
        self.depth_plot = self.query_one("#depth-plot", LinePlot)
        self.error_plot = self.query_one("#error-plot", LinePlot)
        self.heading_plot = self.query_one("#heading-plot", LinePlot)
        self._heading_deg = self._ref_heading_deg = float("nan")
        self.panels = [
            self.query_one(StatePanel),
            self.query_one(ActuationPanel),
            self.query_one(ObserverPanel),
            self.query_one(PosePanel),
            self.query_one(HealthPanel),
        ]
        self.cmdline = self.query_one("#cmdline", Static)
        self.query_one("#state").border_title = "Safety"
        self.query_one("#actuation").border_title = "Thrusters"
        self.query_one("#observer").border_title = "Observer · RPD terms"
        self.query_one("#pose").border_title = "Pose · axes · pilot"
        self.query_one("#health").border_title = "Health"
        self.events = self.query_one("#events", RichLog)
        self.events.border_title = "Events"
        self.events.can_focus = False  # the arrow keys nudge the set-point, they do not scroll
        self.footer = self.query_one(Footer)
        self._fit_footer(self.size.width)
        self._plots = [self.depth_plot, self.heading_plot, self.error_plot]
        self.set_interval(1.0 / self.refresh_hz, self._frame)
        self._attach()

    def _frame(self) -> None:
        """One frame: the queued statuses are taken, then every plot and panel with new data re-renders,
        painted in one screen update."""
        self.frames += 1
        while self._inbox:
            self._take_status(self._inbox.popleft())
        self.lost_banner.check()
        with self.batch_update():
            for panel in self.panels:
                panel.redraw_if_dirty()
            if self.frames % PLOT_EVERY == 0:
                for plot in self._plots:
                    plot.redraw_if_dirty()

    def on_resize(self, event: events.Resize) -> None:
        self._fit_footer(event.size.width)

    def _fit_footer(self, width: int) -> None:
        """Keep every key visible: compact below 150 columns, palette key hidden below 100."""
        if self.footer is not None:
            self.footer.compact = width < 150
            self.footer.show_command_palette = width >= 100

    @work(thread=True, exclusive=True, group="connect")
    def _attach(self) -> None:
        """Open the client (in a thread: zenoh's open can take ~0.5 s) and subscribe."""
        with self._lifecycle:
            if self._detached:
                return
            if self.client is None and self._client_factory is not None:
                self.client = self._client_factory()
            client = self.client
        assert client is not None
        try:
            client.open(wait_s=math.inf, cancel=self._detach_event)  # the loop may start later
        except Exception as err:  # a malformed endpoint, or the app quit while waiting
            self.post_message(CommandResult("connect", False, f"cannot open zenoh session: {err}"))
            return
        with self._lifecycle:
            if self._detached:  # the app quit while the session was opening
                self._release(client)
                return
            client.set_listeners(self._post_status, self._post_presence)
        self.post_message(CommandResult("connect", True, self._target()))

    def _post_status(self, record: dict[str, Any]) -> None:
        """zenoh's thread: type the status and queue it for the next frame (``deque.append`` is thread-safe)."""
        status = LoopStatus.of(record)
        self._inbox.append(status)
        self._newest = status

    def newest_status(self) -> LoopStatus:
        """The newest status received, drawn or not yet: what a key acts on (an empty one before the first).

        ``status`` is the one the screen shows, up to a frame older: a key pressed twice in one
        frame must act on what the loop already did (the second "c" after a switch)."""
        return self._newest or self.status or NO_STATUS

    def _post_presence(self, alive: bool) -> None:
        self.post_message(LoopPresence(alive))

    def on_unmount(self) -> None:
        with self._lifecycle:
            self._detached = True
            self._detach_event.set()
            if self.client is not None:
                self._release(self.client)

    def _release(self, client: LoopClient) -> None:
        """Stop the callbacks; close the session if this app opened it."""
        client.set_listeners(None, None)
        if self._client_factory is not None:
            client.close()

    # ---- incoming --------------------------------------------------------------

    def _take_status(self, status: LoopStatus) -> None:
        """One status, in arrival order: events for what changed, plots, panels, banners, header."""
        previous = self.status
        self.status = status
        self._note_changes(previous, status)
        self.lost_banner.note_status()
        if math.isfinite(status.t_s):
            self._plot(status.t_s, status)
        for panel in self.panels:
            panel.show(status)
        self.alarm_banner.show(status)
        self._answer_takeover(status)
        sub_title = f"{status.vehicle_id or '?'} · {status.vehicle or '?'} · {self.control_label(status)}"
        if sub_title != self.sub_title:  # the header re-renders on every change
            self.sub_title = sub_title

    def control_label(self, status: LoopStatus) -> str:
        """Who is in control, as the header shows it: "in control", "watching (NAME in control)"."""
        lease = status.control
        if lease is None or lease.holder is None:
            return "nobody in control"
        if self.client is not None and lease.tag == self.client.tag:
            return "YOU are in control"
        return f"watching ({lease.holder} in control)"

    def action_take_control(self) -> None:
        """Ask to take control over from another operator, after confirmation (they are asked in turn)."""
        lease = self.newest_status().control
        holder = lease.holder if lease is not None else None

        def confirmed(yes: bool | None) -> None:
            if yes:
                self.send("take_control", force=True)

        self.push_screen(
            ConfirmScreen(
                f"Take control from {holder or 'nobody'}? They are asked; they can only watch then.", "Take control"
            ),
            confirmed,
        )

    def _answer_takeover(self, status: LoopStatus) -> None:
        """In control and someone asks for it: ask this operator, once per request."""
        lease = status.control
        request = lease.request if lease is not None else None
        if lease is None or request is None or self.client is None or lease.tag != self.client.tag:
            return
        key = (request.tag, lease.since_s)
        if key == getattr(self, "_asked", None):
            return
        self._asked = key

        def answered(yes: bool | None) -> None:
            self.send("answer_takeover", allow=bool(yes))

        self.push_screen(
            ConfirmScreen(
                f"{request.by} asks to take control (theirs in "
                f"{request.in_s if math.isfinite(request.in_s) else 0:.0f} s without an answer). Hand over?",
                "Hand over",
            ),
            answered,
        )

    def _note_changes(self, old: LoopStatus | None, new: LoopStatus) -> None:
        """Log state, controller, trajectory and alarm changes in the events panel."""
        if old is None or new.state != old.state:
            self._event(f"{new.state}: {new.reason}", "bold red3" if new.state == "FAILSAFE" else "bold")
        if old is None:
            if (alarm := new.alarm_info) is not None:
                self._event(f"ALARM {alarm.text}", "bold red3")
            return
        if new.axes != old.axes:
            self._event(f"axes {','.join(old.axes)} -> {','.join(new.axes)}", "deep_sky_blue1")
        holder = new.control.holder if new.control is not None else None
        old_holder = old.control.holder if old.control is not None else None
        if holder != old_holder:
            self._event(f"control: {old_holder or 'nobody'} -> {holder or 'nobody'}", "bold")
        if new.controller != old.controller:
            self._event(f"controller {old.controller} -> {new.controller}", "deep_sky_blue1")
        if new.trajectory_running != old.trajectory_running:
            verb = "started" if new.trajectory_running else "stopped"
            self._event(f"trajectory {new.trajectory} {verb}", "")
        alarm, old_alarm = new.alarm_info, old.alarm_info
        if alarm is not None and (old_alarm is None or alarm.text != old_alarm.text):
            self._event(f"ALARM {alarm.text}", "bold red3")

    def _event(self, text: str, style: str) -> None:
        t_s = self.status.t_s if self.status is not None else math.nan
        stamp = Text(f"{t_s:7.1f} " if math.isfinite(t_s) else "      - ", style="grey50")
        self.events.write(stamp + Text(text, style=style))

    def _plot(self, t_s: float, status: LoopStatus) -> None:
        self.depth_plot.push(t_s, (status.depth_m, status.ref_depth_m))
        self.error_plot.push(t_s, (status.error_m,))
        pose, ref = status.pose, status.ref_pose
        self._heading_deg = unwrap_deg(self._heading_deg, pose.get("yaw_rad"))  # the short way: no 360° jumps
        controlled = "yaw" in status.axes
        self._ref_heading_deg = (
            unwrap_deg(
                self._heading_deg if not math.isfinite(self._ref_heading_deg) else self._ref_heading_deg,
                ref.get("yaw_rad"),
            )
            if controlled
            else math.nan
        )
        self.heading_plot.push(t_s, (self._heading_deg, self._ref_heading_deg))

    def on_loop_presence(self, message: LoopPresence) -> None:
        self.lost_banner.note_presence(message.alive)

    def on_command_result(self, message: CommandResult) -> None:
        self.results.append(message)
        if message.cmd == "connect":
            self.sub_title = message.reason if message.ok else "not connected"
            if message.ok:
                self.lost_banner.target = message.reason
                return
        mark, style = ("✔", "green3") if message.ok else ("✘", "bold red3")
        verb = "ok" if message.ok else "REFUSED"
        why = f": {message.reason}" if message.reason else ""
        self.cmdline.update(Text(f"{mark} {message.cmd} {verb}{why}", style=style))
        self._event(f"{mark} {message.cmd}{why}", "green3" if message.ok else "red3")
        if not message.ok:
            self.notify(f"{message.cmd}: {message.reason}", title="Refused", severity="error", markup=False)
        elif message.cmd == "shutdown":
            self.exit(0)

    # ---- outgoing --------------------------------------------------------------

    def send(self, cmd: str, **args: Any) -> None:
        """Send one command to the loop in a worker thread; the reply comes back as a message."""
        self.send_chain([(cmd, args)])

    def send_chain(self, steps: Sequence[tuple[str, dict[str, Any]]]) -> None:
        """Send commands one after another, stopping at the first refusal."""
        self.cmdline.update(f"[dim]… {' + '.join(cmd for cmd, _ in steps)} sent[/]")
        self._request_worker(list(steps))

    @work(thread=True, group="commands")
    def _request_worker(self, steps: list[tuple[str, dict[str, Any]]], quiet: bool = False) -> None:
        for cmd, args in steps:
            client = self.client
            ok, reason = client.request(cmd, **args) if client else (False, "not connected yet")
            if not (quiet and ok):  # a repeating pilot key would flood the event log with its acks
                self.post_message(CommandResult(cmd, ok, reason, dict(args)))
            if not ok:
                return

    def action_estop(self) -> None:
        """Zero thrust and disarm (no confirmation, always bound)."""
        self.send("estop")

    def action_arm(self) -> None:
        """Ask for confirmation, then arm."""

        def confirmed(yes: bool | None) -> None:
            if yes:
                self.send("arm")
            else:
                self.cmdline.update("[dim]arm cancelled[/]")

        vehicle = self.newest_status().vehicle_id or (self.client.vehicle_id if self.client else "?")
        self.push_screen(ConfirmScreen(f"Arm {vehicle}? The thrusters will run.", "Arm"), confirmed)

    def action_disarm(self) -> None:
        self.send("disarm")

    def action_cycle_controller(self) -> None:
        """Switch to the next controller the loop lists (pd -> rpd -> pid -> pd)."""
        status = self.newest_status()
        names = list(status.controllers or DEFAULT_CONTROLLERS)
        active = status.controller
        nxt = names[(names.index(active) + 1) % len(names)] if active in names else names[0]
        self.send("set_controller", name=nxt)

    def action_set_controller(self, name: str) -> None:
        self.send("set_controller", name=name)

    def action_toggle_trajectory(self) -> None:
        """Stop the running trajectory, or (re)load the paper's and start it."""
        status = self.newest_status()
        if status.trajectory_running:
            self.send("stop_trajectory")
        elif status.trajectory == PAPER_TRAJECTORY:
            self.send("start_trajectory")
        else:
            self.send_chain([("set_reference", {"trajectory": PAPER_TRAJECTORY}), ("start_trajectory", {})])

    def action_hold(self) -> None:
        self.send("hold")

    def action_nudge_up(self) -> None:
        """Move the hold set-point shallower (depth is positive down)."""
        self.send("nudge", delta_m=-self.nudge_step_m)

    def action_nudge_down(self) -> None:
        self.send("nudge", delta_m=self.nudge_step_m)

    def action_heading_left(self) -> None:
        """Heading set-point 5° to port (needs closed-loop yaw; the loop says why otherwise)."""
        self.send("nudge", axis="yaw", delta_deg=-HEADING_STEP_DEG)

    def action_heading_right(self) -> None:
        self.send("nudge", axis="yaw", delta_deg=HEADING_STEP_DEG)

    def action_cycle_axes(self) -> None:
        """Switch to the next axis set the loop lists (bumpless; "all" needs a position fix)."""
        status = self.newest_status()
        sets = list(status.axis_sets or DEFAULT_AXIS_SETS)
        active = ",".join(status.axes)
        nxt = sets[(sets.index(active) + 1) % len(sets)] if active in sets else sets[0]
        self.send("set_axes", axes=nxt)

    def action_set_axes(self, axes: str) -> None:
        self.send("set_axes", axes=axes)

    def action_pilot(self, stick: str, sign: int) -> None:
        """One pilot stick at ``PILOT_LEVEL`` while the key repeats (dead-man ``PILOT_TIMEOUT_S``)."""
        self._request_worker([("pilot", {stick: PILOT_LEVEL * float(sign), "timeout_s": PILOT_TIMEOUT_S})], quiet=True)

    def action_pilot_stop(self) -> None:
        self.send("pilot")

    def action_ack_alarm(self) -> None:
        self.send("ack_alarm")

    def action_edit_gains(self) -> None:
        """Open the gains form for the active controller; send only what changed."""
        status = self.newest_status()
        gains = dict(status.gains)

        def done(changed: dict[str, Any] | None) -> None:
            if changed:
                self.send("set_gains", gains=changed)
            else:
                self.cmdline.update("[dim]gains unchanged[/]")

        self.push_screen(GainsScreen(status.controller or "?", gains), done)

    def action_quit_and_stop(self) -> None:
        """Ask, then shut the control loop down and quit once it acknowledged."""

        def confirmed(yes: bool | None) -> None:
            if yes:
                self.send("shutdown")

        self.push_screen(ConfirmScreen("Stop the control loop and quit?", "Stop loop"), confirmed)

    def get_system_commands(self, screen: Screen[Any]) -> Iterable[SystemCommand]:
        yield from super().get_system_commands(screen)
        for entry in keys.PALETTE:
            yield SystemCommand(entry.title, entry.help, _action_caller(self, entry.action))
        yield SystemCommand(
            "Take control", "become the operator in control (the others watch)", self.action_take_control
        )
        for name in self.newest_status().controllers or DEFAULT_CONTROLLERS:
            yield SystemCommand(
                f"Switch to {str(name).upper()}",
                "bumpless controller switch",
                _action_caller(self, f"set_controller({name!r})"),
            )
        for axes in self.newest_status().axis_sets or DEFAULT_AXIS_SETS:
            yield SystemCommand(
                f"Axes {axes}",
                "closed-loop axes (bumpless; all needs a position fix)",
                _action_caller(self, f"set_axes({axes!r})"),
            )


def _action_caller(app: App[Any], action: str) -> Callable[[], Any]:
    return lambda: app.run_action(action)


def make_app(
    vehicle_id: str, connect: Sequence[str], zenoh_config: str | None = None, name: str | None = None, **options: Any
) -> GroundStationApp:
    """The app attached to the loop of ``vehicle_id`` reachable at ``connect`` (tests reuse this).

    ``zenoh_config``: security settings (``drivers.zenoh.session``); ``name``: the operator's
    name shown to the others. ``options`` go to ``GroundStationApp`` (``nudge_step_m``, ``window_s``).
    """
    options.setdefault("target", f"{vehicle_id} via {', '.join(connect)}")
    return GroundStationApp(
        client_factory=lambda: LoopClient(vehicle_id, connect, zenoh_config=zenoh_config, name=name), **options
    )


def run_tui(vehicle_id: str, connect: list[str], zenoh_config: str | None = None, name: str | None = None) -> int:
    """``groundstation tui``: run the TUI in this terminal until the operator quits."""
    app = make_app(vehicle_id, connect, zenoh_config, name)
    app.run()
    return int(app.return_code or 0)
