//! Drawing the console: a header (state, speed, armed, drop counter, alarms, the
//! bus's health per CAN channel), an
//! orbit per radial sensor plane with the backup clearance circle, the currents per
//! axis, the log with the controller's answers and the command line.

use super::input::LineEditor;
use super::model::{LogKind, Model};
use amb_controller::AlarmFlags;
use amb_units::{m_to_mm, m_to_um};
use ratatui::layout::{Constraint, Layout, Position, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Circle, Line as CLine, Points};
use ratatui::widgets::{Block, Paragraph};
use ratatui::Frame;
use rig_io::convert;
use rig_io::message::{AXES, PLANES};

/// A heartbeat older than this is shown as missing, s.
const STALE_S: f64 = 1.0;

/// Draw the whole screen.
pub fn draw(f: &mut Frame, m: &Model, input: &LineEditor) {
    let [head, mid, log, cmd] = Layout::vertical([
        Constraint::Length(5),
        Constraint::Fill(3),
        Constraint::Fill(2),
        Constraint::Length(3),
    ])
    .areas(f.area());
    header(f, head, m);
    let mut cols = vec![Constraint::Fill(1); PLANES];
    cols.push(Constraint::Length(52));
    let areas = Layout::horizontal(cols).split(mid);
    for j in 0..PLANES {
        orbit(f, areas[j], m, j);
    }
    currents(f, areas[PLANES], m);
    log_pane(f, log, m);
    command_line(f, cmd, m, input);
}

fn rpm(w: f64) -> String {
    format!("{:.0}", amb_units::rad_s_to_rpm(w))
}

fn header(f: &mut Frame, area: Rect, m: &Model) {
    let title = format!(
        " amb console  {}  node {}{} ",
        m.bus,
        m.node,
        m.rig
            .as_ref()
            .map(|r| format!("  rig {}", r.name))
            .unwrap_or_default()
    );
    let block = Block::bordered().title(title);
    let bold = Style::default().add_modifier(Modifier::BOLD);
    let lines = match m.status {
        None => vec![
            Line::from(Span::styled(
                "state ?  (waiting for the controller's heartbeat)",
                bold,
            )),
            Line::from(format!("{} frames seen", m.messages)),
        ],
        Some(s) => {
            let age = m
                .status_at
                .map_or(f64::INFINITY, |t| t.elapsed().as_secs_f64());
            let alarms = AlarmFlags(s.alarms);
            let state_style = match convert::state_from_code(s.state) {
                Some(amb_controller::State::Levitated | amb_controller::State::Spinning) => {
                    bold.fg(Color::Green)
                }
                Some(amb_controller::State::EStop | amb_controller::State::Dropped) => {
                    bold.fg(Color::Red)
                }
                _ => bold.fg(Color::Yellow),
            };
            let mut l1 = vec![
                Span::raw("state "),
                Span::styled(convert::state_name(s.state), state_style),
                Span::raw(format!("  armed {}", if s.armed { "yes" } else { "no" })),
                Span::raw(format!("  speed {} rpm", rpm(s.speed_rad_s))),
                Span::raw(format!(
                    "  setpoint {} rpm",
                    m.setpoint_rad_s.map_or("?".into(), rpm)
                )),
                Span::raw(format!(
                    "  drive {}  brake {}",
                    if s.drive_enabled { "on" } else { "off" },
                    if s.brake_engaged { "on" } else { "off" }
                )),
                Span::raw(format!("  drops {}", s.drop_counter)),
                Span::raw("  alarms "),
                Span::styled(
                    alarms.to_string(),
                    if alarms.is_empty() {
                        Style::default()
                    } else {
                        bold.fg(Color::Red)
                    },
                ),
            ];
            if age > STALE_S {
                l1.push(Span::styled(
                    format!("  NO HEARTBEAT for {age:.1} s"),
                    bold.fg(Color::Red),
                ));
            }
            let mut l2 = vec![Span::raw(format!(
                "cycle {}  amplifiers {:05b}{}  saturated {:05b}{}",
                s.cycle,
                m.amp_enabled,
                if m.amp_timeout {
                    " (command timeout)"
                } else {
                    ""
                },
                s.saturated,
                if s.recorder_fault {
                    "  RECORDER FAULT"
                } else {
                    ""
                }
            ))];
            if let Some(a) = &m.last_answer {
                l2.push(Span::raw("  last: "));
                l2.push(Span::styled(a.text.clone(), log_style(a.kind)));
            }
            let mut lines = vec![Line::from(l1), Line::from(l2)];
            // The CAN channels' state, counters and losses (SocketCAN links only);
            // highlighted when a channel is not error-active or the bus is faulty.
            if let Some((text, alarming)) = m.bus_line() {
                lines.push(Line::from(Span::styled(
                    text,
                    if alarming {
                        bold.fg(Color::Red)
                    } else {
                        Style::default()
                    },
                )));
            }
            lines
        }
    };
    f.render_widget(Paragraph::new(lines).block(block), area);
}

/// One plane's orbit: the trail, the latest point, the clearance circle.
fn orbit(f: &mut Frame, area: Rect, m: &Model, j: usize) {
    let plane = m.plane(j);
    let axes = if m.rig.is_some() {
        "x horiz, y up"
    } else {
        "sensor axes"
    };
    let block = Block::bordered().title(format!(" orbit {} ({axes}) ", m.plane_name(j)));
    let inner = block.inner(area);
    f.render_widget(block, area);
    let [canvas_area, text_area] =
        Layout::vertical([Constraint::Min(3), Constraint::Length(2)]).areas(inner);
    // Plot in µm.
    let um = amb_units::UM_PER_M;
    let trail: Vec<(f64, f64)> = m
        .orbit
        .get(j)
        .map(|r| r.iter().map(|(x, y)| (x * um, y * um)).collect())
        .unwrap_or_default();
    let clearance_um = plane.and_then(|p| p.clearance_m).map(|c| c * um);
    let extent = trail
        .iter()
        .fold(0.0_f64, |a, (x, y)| a.max(x.abs()).max(y.abs()));
    let half_y = 1.2 * clearance_um.unwrap_or(0.0).max(extent).max(10.0);
    // Braille: 2 × 4 dots a cell and a cell about twice as high as wide: a circle is
    // round when x spans w/(2h) times the y range.
    let (w, h) = (
        canvas_area.width.max(1) as f64,
        canvas_area.height.max(1) as f64,
    );
    let half_x = half_y * w / (2.0 * h);
    let last = m.orbit.get(j).and_then(|r| r.last());
    let canvas = Canvas::default()
        .marker(Marker::Braille)
        .x_bounds([-half_x, half_x])
        .y_bounds([-half_y, half_y])
        .paint(|ctx| {
            ctx.draw(&CLine::new(-half_x, 0.0, half_x, 0.0, Color::DarkGray));
            ctx.draw(&CLine::new(0.0, -half_y, 0.0, half_y, Color::DarkGray));
            if let Some(c) = clearance_um {
                ctx.draw(&Circle::new(0.0, 0.0, c, Color::Yellow));
            }
            ctx.layer();
            ctx.draw(&Points::new(&trail, Color::Cyan));
            if let Some((x, y)) = last {
                ctx.layer();
                ctx.draw(&Points::new(&[(x * um, y * um)], Color::White));
            }
        });
    f.render_widget(canvas, canvas_area);
    let valid = m.plane_valid.get(j).copied().unwrap_or(false);
    let l1 = match last {
        Some((x, y)) => format!(
            "x {:+.4} y {:+.4} mm  |r| {:.4} mm{}",
            m_to_mm(x),
            m_to_mm(y),
            m_to_mm(x.hypot(y)),
            if valid { "" } else { "  (reading invalid)" }
        ),
        None => "no sensor sample yet".into(),
    };
    let l2 = match plane {
        Some(p) => format!(
            "clearance {}  air gap {}{}",
            p.clearance_m
                .map_or("?".into(), |c| format!("{:.4} mm", m_to_mm(c))),
            p.air_gap_m
                .map_or("?".into(), |g| format!("{:.3} mm", m_to_mm(g))),
            match (last, p.clearance_m) {
                (Some((x, y)), Some(c)) if c > 0.0 =>
                    format!("  r/c {:.0} %", 100.0 * x.hypot(y) / c),
                _ => String::new(),
            }
        ),
        None => "clearance unknown (give --rig)".into(),
    };
    f.render_widget(
        Paragraph::new(vec![Line::from(l1), Line::from(l2)]),
        text_area,
    );
}

fn currents(f: &mut Frame, area: Rect, m: &Model) {
    let block = Block::bordered().title(" currents (A) and positions ");
    let mut lines = vec![Line::from(Span::styled(
        format!(
            "{:<20} {:>7} {:>7} {:>8} en",
            "axis", "command", "meas", "pos µm"
        ),
        Style::default().add_modifier(Modifier::BOLD),
    ))];
    let bar_w = 10usize;
    for k in 0..AXES {
        let cmd = m.current_cmd_a.map(|c| c[k]);
        let meas = m.current_meas_a.map(|c| c[k]);
        let pos = m.status.map(|s| s.position_m[k]);
        let en = m.enable_mask & (1 << k) != 0;
        let imax = m
            .rig
            .as_ref()
            .and_then(|r| r.max_current_a.get(k).copied())
            .filter(|i| *i > 0.0);
        let fmt = |v: Option<f64>, p: usize| v.map_or("?".into(), |v| format!("{v:+.p$}"));
        let mut name = m.axis_name(k);
        if name.chars().count() > 20 {
            // Keep the end (the axis), drop the middle of a long AMB name.
            let c: Vec<char> = name.chars().collect();
            name = c[..9]
                .iter()
                .chain(['…'].iter())
                .chain(c[c.len() - 10..].iter())
                .collect();
        }
        lines.push(Line::from(format!(
            "{:<20} {:>7} {:>7} {:>8} {}",
            name,
            fmt(cmd, 3),
            fmt(meas, 3),
            fmt(pos.map(m_to_um), 1),
            if en { "on" } else { "off" }
        )));
        if let (Some(i), Some(imax)) = (meas.or(cmd), imax) {
            let n = ((i.abs() / imax).clamp(0.0, 1.0) * bar_w as f64).round() as usize;
            lines.push(Line::from(vec![
                Span::raw(format!("{:<20} ", "")),
                Span::styled("█".repeat(n), Style::default().fg(Color::Cyan)),
                Span::raw(format!("{} of {imax:.1}", "·".repeat(bar_w - n))),
            ]));
        }
    }
    if let Some(w) = m.measured_speed_rad_s {
        lines.push(Line::from(format!(
            "measured speed {} rpm (sample {})",
            rpm(w),
            m.sample_cycle.unwrap_or(0)
        )));
    }
    f.render_widget(Paragraph::new(lines).block(block), area);
}

fn log_style(k: LogKind) -> Style {
    match k {
        LogKind::Input => Style::default().add_modifier(Modifier::BOLD),
        LogKind::Ok => Style::default().fg(Color::Green),
        LogKind::Refused => Style::default().fg(Color::Red).add_modifier(Modifier::BOLD),
        LogKind::Error => Style::default().fg(Color::Red),
        LogKind::Event => Style::default().fg(Color::Yellow),
    }
}

fn log_pane(f: &mut Frame, area: Rect, m: &Model) {
    let block = Block::bordered().title(" log ");
    let rows = block.inner(area).height as usize;
    let lines: Vec<Line> = m
        .log
        .iter()
        .skip(m.log.len().saturating_sub(rows))
        .map(|l| {
            let prefix = match l.kind {
                LogKind::Input => "> ",
                LogKind::Refused => "REFUSED ",
                _ => "  ",
            };
            Line::from(Span::styled(
                format!("{prefix}{}", l.text),
                log_style(l.kind),
            ))
        })
        .collect();
    f.render_widget(Paragraph::new(lines).block(block), area);
}

fn command_line(f: &mut Frame, area: Rect, m: &Model, input: &LineEditor) {
    let title = match &m.busy {
        Some(b) => format!(" running: {b}  (a new line cancels it) "),
        None => " command: arm levitate spin <rpm> drop <all|x|y|amb n [x|y]> brake [s] coast estop reset status wait …  (Enter runs; Esc, q or quit exits) ".into(),
    };
    let block = Block::bordered().title(title);
    let inner = block.inner(area);
    let text = input.text();
    f.render_widget(Paragraph::new(format!("> {text}")).block(block), area);
    let x = inner.x + 2 + input.cursor() as u16;
    f.set_cursor_position(Position::new(
        x.min(inner.x + inner.width.saturating_sub(1)),
        inner.y,
    ));
}
