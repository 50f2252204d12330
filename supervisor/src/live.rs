//! The live view: a ratatui dashboard at about 10 Hz on a terminal, or one
//! plain status line per second when stdout is not one. It runs in the
//! supervisor, which is outside the control path: it never slows the loop.

use std::io::{IsTerminal, Stdout, Write};

use ratatui::backend::CrosstermBackend;
use ratatui::crossterm::{cursor, execute, terminal};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Gauge, Paragraph, Row, Table};
use ratatui::Terminal;

use rrr_common::report::PeerState;

use crate::Monitor;

/// Where the run stands, as the dashboard says it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunState {
    WaitingForPeers,
    Running,
    SafeStopped,
    Finished,
    PlantDead,
    /// Ended otherwise (terminated, plant aborted).
    Stopped,
}

impl std::fmt::Display for RunState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RunState::WaitingForPeers => "waiting for peers",
            RunState::Running => "running",
            RunState::SafeStopped => "safe-stopped",
            RunState::Finished => "finished",
            RunState::PlantDead => "plant dead",
            RunState::Stopped => "stopped",
        })
    }
}

/// What the dashboard says about the run and the processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LiveState {
    pub run: RunState,
    pub plant: PeerState,
    pub controller: PeerState,
}

impl Default for LiveState {
    fn default() -> Self {
        Self {
            run: RunState::WaitingForPeers,
            plant: PeerState::Waiting,
            controller: PeerState::Waiting,
        }
    }
}

/// The latest values per joint.
struct JointNow {
    e: f64,
    e_bar: f64,
    tau: f64,
    s_ratio: f64,
}

fn joints(mon: &Monitor) -> [JointNow; 3] {
    let (row, c) = (mon.last_row, mon.last_ctrl);
    core::array::from_fn(|i| JointNow {
        e: row.map_or(f64::NAN, |r| r.e()[i]),
        e_bar: c.map_or(f64::NAN, |c| c.signals.e_bar[i]),
        tau: row.map_or(f64::NAN, |r| r.tau_applied[i]),
        s_ratio: c.map_or(f64::NAN, |c| c.signals.s[i].abs() / c.signals.s_bound[i]),
    })
}

fn us(h: &crate::Latency, q: f64) -> f64 {
    if h.0.is_empty() {
        f64::NAN
    } else {
        h.0.value_at_quantile(q) as f64 / 1000.0
    }
}

pub struct LiveView {
    terminal: Option<Terminal<CrosstermBackend<Stdout>>>,
    enabled: bool,
    last_ns: u64,
    lines: u64,
}

impl LiveView {
    /// `enabled`: `--live` was given. On a terminal it takes the alternate
    /// screen (no raw mode, so Ctrl-C still sends SIGINT).
    pub fn new(enabled: bool) -> Self {
        let mut terminal = None;
        if enabled && std::io::stdout().is_terminal() {
            let mut out = std::io::stdout();
            if execute!(out, terminal::EnterAlternateScreen, cursor::Hide).is_ok() {
                terminal = Terminal::new(CrosstermBackend::new(std::io::stdout())).ok();
            }
        }
        Self {
            terminal,
            enabled,
            last_ns: 0,
            lines: 0,
        }
    }

    /// Redraw if due: every 100 ms on a terminal, every second as a line.
    pub fn update(&mut self, mon: &Monitor, st: &LiveState, now_ns: u64, force: bool) {
        if !self.enabled {
            return;
        }
        let period = if self.terminal.is_some() {
            100_000_000
        } else {
            1_000_000_000
        };
        if !force && self.lines > 0 && now_ns.saturating_sub(self.last_ns) < period {
            return;
        }
        self.last_ns = now_ns;
        self.lines += 1;
        match self.terminal.as_mut() {
            Some(t) => {
                let _ = t.draw(|f| draw(f, mon, st));
            }
            None => {
                let mut out = std::io::stdout();
                let _ = writeln!(out, "{}", status_line(mon, st));
                let _ = out.flush();
            }
        }
    }

    /// Give the terminal back.
    pub fn finish(&mut self) {
        if self.terminal.take().is_some() {
            let _ = execute!(
                std::io::stdout(),
                cursor::Show,
                terminal::LeaveAlternateScreen
            );
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.finish();
    }
}

/// The non-terminal form: one line with everything the dashboard shows.
pub fn status_line(mon: &Monitor, st: &LiveState) -> String {
    let t = &mon.timing;
    let mut s = format!(
        "[live] {} k {}/{} | plant {} controller {}",
        st.run,
        mon.last_plant_k.map_or(0, |k| k + 1),
        mon.samples,
        st.plant,
        st.controller
    );
    for (i, j) in joints(mon).iter().enumerate() {
        s.push_str(&format!(
            " | joint {} e {:+.2e} ebar {:+.2e} tau {:+.2} |s|/s_bound {:.2}{}",
            i + 1,
            j.e,
            j.e_bar,
            j.tau,
            j.s_ratio,
            if j.s_ratio >= 1.0 { " OUT" } else { "" }
        ));
    }
    s.push_str(&format!(
        " | lateness p50/p99/max {:.1}/{:.1}/{:.1} us | rtt p50/p99/max {:.1}/{:.1}/{:.1} us | misses {}",
        us(&t.tick_lateness, 0.5),
        us(&t.tick_lateness, 0.99),
        us(&t.tick_lateness, 1.0),
        us(&t.rtt, 0.5),
        us(&t.rtt, 0.99),
        us(&t.rtt, 1.0),
        mon.deadline_misses
    ));
    s
}

fn peer_color(s: PeerState) -> Color {
    match s {
        PeerState::Alive | PeerState::Finished | PeerState::EndOfRun => Color::Green,
        PeerState::Waiting | PeerState::Unknown => Color::Yellow,
        PeerState::Hung | PeerState::Dead | PeerState::Aborted => Color::Red,
    }
}

fn run_color(s: RunState) -> Color {
    match s {
        RunState::Running | RunState::Finished => Color::Green,
        RunState::WaitingForPeers => Color::Yellow,
        RunState::SafeStopped | RunState::PlantDead | RunState::Stopped => Color::Red,
    }
}

fn latency_line(name: &str, h: &crate::Latency) -> Line<'static> {
    Line::from(format!(
        "{name:<13} p50 {:.1} us  p99 {:.1} us  max {:.1} us",
        us(h, 0.5),
        us(h, 0.99),
        us(h, 1.0)
    ))
}

/// A panel of the dashboard: a bordered block with a title.
fn framed(title: &str) -> Block<'_> {
    Block::default().borders(Borders::ALL).title(title)
}

fn draw(f: &mut ratatui::Frame, mon: &Monitor, st: &LiveState) {
    let area = f.area();
    let rows = Layout::vertical([
        Constraint::Length(3),
        Constraint::Length(6),
        Constraint::Length(5),
        Constraint::Length(5),
        Constraint::Min(0),
    ])
    .split(area);
    let header = Line::from(vec![
        Span::styled(
            format!(" {} ", st.run),
            Style::default()
                .fg(run_color(st.run))
                .add_modifier(Modifier::BOLD),
        ),
        Span::raw(format!(
            "  {} {}  k {}/{}  Ts {} s",
            mon.mode.name(),
            mon.law.name(),
            mon.last_plant_k.map_or(0, |k| k + 1),
            mon.samples,
            mon.ts
        )),
    ]);
    f.render_widget(
        Paragraph::new(header).block(framed(" rrr supervisor ")),
        rows[0],
    );

    let js = joints(mon);
    let table_rows = js.iter().enumerate().map(|(i, j)| {
        Row::new(vec![
            format!("joint {}", i + 1),
            format!("{:+.3e}", j.e),
            format!("{:+.3e}", j.e_bar),
            format!("{:+8.3}", j.tau),
            format!("{:.3}", j.s_ratio),
        ])
        .style(Style::default().fg(if j.s_ratio >= 1.0 {
            Color::Red
        } else {
            Color::Reset
        }))
    });
    let table = Table::new(
        table_rows,
        [
            Constraint::Length(8),
            Constraint::Length(12),
            Constraint::Length(12),
            Constraint::Length(10),
            Constraint::Length(12),
        ],
    )
    .header(
        Row::new(vec!["", "e [rad]", "ē [rad]", "τ [Nm]", "|s|/s_bound"])
            .style(Style::default().add_modifier(Modifier::BOLD)),
    )
    .block(framed(" joints "));
    f.render_widget(table, rows[1]);

    let gauges =
        Layout::vertical([Constraint::Length(1); 3]).split(framed(" S^rs ").inner(rows[2]));
    f.render_widget(framed(" |s_i| / s_bound (red: outside S^rs) "), rows[2]);
    for (i, j) in js.iter().enumerate() {
        let r = if j.s_ratio.is_finite() {
            j.s_ratio
        } else {
            0.0
        };
        let g = Gauge::default()
            .gauge_style(Style::default().fg(if r >= 1.0 { Color::Red } else { Color::Green }))
            .ratio(r.clamp(0.0, 1.0))
            .label(format!("joint {}: {:.3}", i + 1, r));
        f.render_widget(g, gauges[i]);
    }

    let t = &mon.timing;
    let timing = vec![
        latency_line("tick lateness", &t.tick_lateness),
        latency_line("round trip", &t.rtt),
        Line::from(format!(
            "deadline misses {}  late {}  lost telemetry {}",
            mon.deadline_misses,
            mon.late_commands,
            mon.faults.lost_plant_telemetry + mon.faults.lost_controller_telemetry
        )),
    ];
    f.render_widget(
        Paragraph::new(timing).block(framed(" timing so far ")),
        rows[3],
    );

    let procs = Line::from(vec![
        Span::raw(" plant: "),
        Span::styled(
            st.plant.to_string(),
            Style::default().fg(peer_color(st.plant)),
        ),
        Span::raw("   controller: "),
        Span::styled(
            st.controller.to_string(),
            Style::default().fg(peer_color(st.controller)),
        ),
        Span::raw(match &mon.faults.safe_stop {
            Some(s) => format!("   SAFE STOP at k {}: {}", s.k, s.reason),
            None => String::new(),
        }),
    ]);
    f.render_widget(Paragraph::new(procs).block(framed(" processes ")), rows[4]);
}
