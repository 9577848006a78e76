//! The terminal view of `skybus top` (ratatui): a header line, the task table and the topic
//! table, refreshed twice a second; `q`, Esc or Ctrl-C quits, and it leaves by itself when the
//! deployment ends.

use super::{Attached, Health, Snapshot, TaskRow, TopicRow};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Cell, Paragraph, Row, Table};
use ratatui::Frame;
use std::time::{Duration, Instant};

/// How often the pages are read.
const REFRESH: Duration = Duration::from_millis(500);

/// Why the view closed.
#[derive(Debug, PartialEq, Eq)]
pub enum Exit {
    /// The user quit.
    Quit,
    /// The deployment ended.
    Ended,
}

/// Runs the live view until the user quits or the deployment ends.
pub fn run(mut attached: Attached) -> std::io::Result<(Exit, Snapshot)> {
    let mut terminal = ratatui::try_init()?;
    let result = (|| {
        let mut snap = attached.sample();
        let mut next = Instant::now();
        loop {
            if Instant::now() >= next {
                snap = attached.sample();
                next = Instant::now() + REFRESH;
                terminal.draw(|f| draw(f, &snap))?;
                if snap.ended {
                    return Ok((Exit::Ended, snap));
                }
            }
            let wait = next.saturating_duration_since(Instant::now());
            if event::poll(wait)? {
                if let Event::Key(k) = event::read()? {
                    let ctrl_c =
                        k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
                    if k.kind == KeyEventKind::Press
                        && (ctrl_c || matches!(k.code, KeyCode::Char('q') | KeyCode::Esc))
                    {
                        return Ok((Exit::Quit, snap));
                    }
                }
            }
        }
    })();
    ratatui::try_restore()?;
    result
}

fn draw(f: &mut Frame, s: &Snapshot) {
    let [head, tasks, topics] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(s.tasks.len() as u16 + 3),
        Constraint::Min(3),
    ])
    .areas(f.area());
    let head_text = format!(
        " skybus top — `{}` (pid {})   logical {:.2} / {:.2} s   platform stalls {} (max {:.0} µs)   q quits",
        s.deployment, s.launcher_pid, s.logical_s, s.end_s, s.stalls, s.max_stall_us
    );
    f.render_widget(
        Paragraph::new(Line::from(head_text)).style(Style::new().add_modifier(Modifier::BOLD)),
        head,
    );
    f.render_widget(task_table(s), tasks);
    f.render_widget(topic_table(s), topics);
}

/// The task table: a row per task, red when late or dead, yellow with misses of its own.
fn task_table(s: &Snapshot) -> Table<'static> {
    Table::new(
        s.tasks.iter().map(task_row),
        [
            Constraint::Length(32),
            Constraint::Length(4),
            Constraint::Length(4),
            Constraint::Length(8),
            Constraint::Length(9),
            Constraint::Length(9),
            Constraint::Length(8),
            Constraint::Length(9),
            Constraint::Length(6),
            Constraint::Length(7),
            Constraint::Length(4),
            Constraint::Length(8),
        ],
    )
    .header(
        Row::new([
            "TASK", "CORE", "PRIO", "RATE Hz", "LAST µs", "PEAK µs", "P99 µs", "MISS o/p",
            "BUDGET", "STALE", "RST", "HEALTH",
        ])
        .style(Style::new().add_modifier(Modifier::BOLD)),
    )
    .block(Block::bordered().title(" tasks "))
}

/// One task's row of the task table.
fn task_row(t: &TaskRow) -> Row<'static> {
    let style = match t.health {
        Health::Late | Health::Dead => Style::new().fg(Color::Red),
        _ if t.misses > t.platform_misses => Style::new().fg(Color::Yellow),
        _ => Style::new(),
    };
    Row::new(vec![
        Cell::from(format!("{}/{}", t.service, t.task)),
        Cell::from(t.core.to_string()),
        Cell::from(t.priority.to_string()),
        Cell::from(format!("{:.1}", t.rate_hz)),
        Cell::from(format!("{:.1}", t.last_us)),
        Cell::from(format!("{:.1}", t.peak_us)),
        Cell::from(t.p99_us.map_or("-".into(), |v| format!("≤{v:.0}"))),
        Cell::from(format!(
            "{}/{}",
            t.misses - t.platform_misses.min(t.misses),
            t.platform_misses
        )),
        Cell::from(t.budget_overruns.to_string()),
        Cell::from(t.stale_reads.to_string()),
        Cell::from(t.restarts.to_string()),
        Cell::from(t.health.label()),
    ])
    .style(style)
}

/// The topic table: a row per topic, yellow when messages were dropped or rejected.
fn topic_table(s: &Snapshot) -> Table<'static> {
    Table::new(
        s.topics.iter().map(topic_row),
        [
            Constraint::Length(26),
            Constraint::Length(30),
            Constraint::Length(8),
            Constraint::Length(10),
            Constraint::Length(4),
            Constraint::Length(10),
            Constraint::Length(8),
            Constraint::Length(8),
            Constraint::Length(7),
        ],
    )
    .header(Row::new(super::TOPIC_COLUMNS).style(Style::new().add_modifier(Modifier::BOLD)))
    .block(Block::bordered().title(" topics "))
}

/// One topic's row of the topic table.
fn topic_row(t: &TopicRow) -> Row<'static> {
    let style = if t.dropped + t.rejected > 0 {
        Style::new().fg(Color::Yellow)
    } else {
        Style::new()
    };
    Row::new(vec![
        Cell::from(t.topic.clone()),
        Cell::from(t.writer.clone()),
        Cell::from(format!("{:.1}", t.rate_hz)),
        Cell::from(t.published.to_string()),
        Cell::from(t.readers.to_string()),
        Cell::from(t.received.to_string()),
        Cell::from(t.dropped.to_string()),
        Cell::from(t.rejected.to_string()),
        Cell::from(t.stale_reads.to_string()),
    ])
    .style(style)
}
