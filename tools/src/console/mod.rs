//! `amb console`: the operator console. A terminal UI (ratatui) that talks to the
//! controller only over the bus: it listens to every frame (the controller's heartbeat,
//! alarms and commands, the plant's sensor samples and amplifier status) and is an
//! operator node (`rig_link::operator`) whose commands the controller acknowledges or
//! refuses with a reason. `--exec SCRIPT` runs a script without the UI.
//!
//! | module | idea |
//! |---|---|
//! | [`model`] | what the console knows: state, speed, setpoint, orbit trails per sensor plane (fixed rings), currents, alarms, drop counter, answers, log |
//! | [`ui`] | the drawing: header, orbits with the clearance circle, currents, log, command line |
//! | [`input`] | the command line: editing, history, quit keys |
//!
//! Threads: the bus thread owns the operator node (and so the bus) and runs the typed
//! lines through the same script runner as `amb operator`; every frame it decodes goes
//! to the shared model. The UI thread draws the model about 20 times a second and
//! reads keys. A line typed while another still runs (a `wait`) cancels the rest of
//! the running one, so that `estop` is never queued behind a wait. The console only
//! listens and sends operator commands: it drains the bus and sleeps (never spins), and
//! a console that falls behind loses frames itself (the shared-memory bus overwrites a
//! slow reader's oldest frames) without holding up the loop.

pub mod input;
pub mod model;
pub mod ui;

use crate::cmd_bus::{ShapeArg, DEFAULT_OPERATOR_NODE};
use crate::rig_link::exit::{BAD_INPUT, FAILED};
use crate::rig_link::operator::{parse_script, Hooks, Operator, StepError, CANCELLED};
use crate::rig_link::signals;
use clap::Args;
use input::{Action, LineEditor};
use model::{LogKind, Model, RigInfo};
use ratatui::crossterm::event::{self, Event};
use rig_io::codec::Shape;
use rig_io::transport::{self, BusSpec};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

#[derive(Args, Debug)]
pub struct ConsoleArgs {
    /// The bus: a SocketCAN interface (`vcan0`), two (`vcan0+vcan1`), or shared memory
    /// (`shm:NAME`).
    #[arg(long, default_value = "shm:amb")]
    pub bus: String,
    /// Frame shape of the bus (default CAN FD, the rigs' [bus] shape).
    #[arg(long, value_enum)]
    pub shape: Option<ShapeArg>,
    /// This node's number (the controller obeys only its configured operator node).
    #[arg(long, default_value_t = DEFAULT_OPERATOR_NODE)]
    pub node: u8,
    /// Run a script without the UI: `levitate; wait levitated; spin 20000; wait speed;
    /// drop all; wait stopped`. Exit code 0 when every step succeeded, 1 when a command
    /// was refused or a wait timed out, 2 on bad input.
    #[arg(long)]
    pub exec: Option<String>,
    /// Rig file (configs/rigs/*.toml): plane and axis names, the orbits in the rig's
    /// axes with the backup clearance circle, the current limits.
    #[arg(long, value_name = "FILE")]
    pub rig: Option<PathBuf>,
}

/// `amb console`: 0 on success, 1 when a command was refused or a wait timed out
/// (`--exec`), 2 on bad input ([`crate::rig_link::exit`]).
pub fn cmd_console(a: &ConsoleArgs) -> ExitCode {
    signals::install();
    let fail = |code: u8, msg: &str| {
        eprintln!("amb: {msg}");
        ExitCode::from(code)
    };
    // Bad input first, before the bus or the terminal is touched.
    let steps = match a.exec.as_deref().map(parse_script) {
        Some(Err(e)) => return fail(BAD_INPUT, &e),
        Some(Ok(s)) => Some(s),
        None => None,
    };
    if let Err(e) = BusSpec::parse(&a.bus) {
        return fail(BAD_INPUT, &e.to_string());
    }
    let rig = match &a.rig {
        Some(p) => match plant_model::RigConfig::load(p) {
            Ok(cfg) => Some(RigInfo::from_rig(&cfg)),
            Err(e) => return fail(BAD_INPUT, &e.to_string()),
        },
        None => None,
    };
    let shape = a.shape.map(Shape::from).unwrap_or_default();
    match steps {
        Some(steps) => {
            let bus = match transport::open(&a.bus, a.node) {
                Ok(b) => b,
                Err(e) => return fail(BAD_INPUT, &e.to_string()),
            };
            let mut op = Operator::new(bus, shape, a.node);
            if let Some(c) = rig.as_ref().and_then(|r| r.controller.clone()) {
                op.set_config(c);
            }
            match op.run(&steps, &mut std::io::stdout()) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => fail(FAILED, &e),
            }
        }
        None => match run_ui(a, shape, rig) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(BAD_INPUT, &e),
        },
    }
}

fn lock(m: &Mutex<Model>) -> MutexGuard<'_, Model> {
    // A panic elsewhere must not take the console's model with it.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Restores the terminal (raw mode off, main screen back) however the UI ends.
struct TerminalGuard;

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        ratatui::restore();
    }
}

/// What the UI thread shares with the bus thread.
struct Shared {
    model: Mutex<Model>,
    /// Lines sent to the bus thread and not yet taken: a running line is cancelled.
    pending: AtomicUsize,
    quit: AtomicBool,
}

fn run_ui(a: &ConsoleArgs, shape: Shape, rig: Option<RigInfo>) -> Result<(), String> {
    let shared = Arc::new(Shared {
        model: Mutex::new(Model::new(&a.bus, a.node, rig)),
        pending: AtomicUsize::new(0),
        quit: AtomicBool::new(false),
    });
    let (tx, rx) = mpsc::channel::<String>();
    let (ready_tx, ready_rx) = mpsc::channel::<Result<(), String>>();
    let (done_tx, done_rx) = mpsc::channel::<()>();
    let worker = {
        let shared = shared.clone();
        let spec = a.bus.clone();
        let node = a.node;
        let config = lock(&shared.model).rig_controller();
        std::thread::Builder::new()
            .name("console-bus".into())
            .spawn(move || {
                bus_thread(&spec, shape, node, config, shared, rx, ready_tx);
                let _ = done_tx.send(());
            })
            .map_err(|e| format!("cannot start the bus thread: {e}"))?
    };
    let opened = ready_rx
        .recv_timeout(Duration::from_secs(30))
        .unwrap_or_else(|e| {
            Err(match e {
                mpsc::RecvTimeoutError::Timeout => {
                    format!("{}: the bus did not open within 30 s", a.bus)
                }
                mpsc::RecvTimeoutError::Disconnected => format!("{}: the bus thread ended", a.bus),
            })
        });
    if let Err(e) = opened {
        shared.quit.store(true, Ordering::SeqCst);
        let _ = worker.join();
        return Err(e);
    }
    let r = {
        let _guard = TerminalGuard;
        ui_loop(&shared, &tx)
    };
    // Stop the bus thread (it leaves any wait within 20 ms, an ack wait within 5 s)
    // so that it closes the bus cleanly.
    shared.quit.store(true, Ordering::SeqCst);
    drop(tx);
    if done_rx.recv_timeout(Duration::from_secs(6)).is_ok() {
        let _ = worker.join();
    }
    r
}

fn ui_loop(shared: &Shared, tx: &mpsc::Sender<String>) -> Result<(), String> {
    let mut terminal = ratatui::try_init().map_err(|e| format!("terminal: {e}"))?;
    let mut editor = LineEditor::new();
    loop {
        if signals::stop_requested() {
            return Ok(());
        }
        let snapshot = lock(&shared.model).clone();
        terminal
            .draw(|f| ui::draw(f, &snapshot, &editor))
            .map_err(|e| format!("terminal: {e}"))?;
        if !event::poll(Duration::from_millis(50)).map_err(|e| format!("terminal: {e}"))? {
            continue;
        }
        // Every event that is waiting, then draw again.
        loop {
            match event::read().map_err(|e| format!("terminal: {e}"))? {
                Event::Key(k) => match editor.handle(k) {
                    Action::Quit => return Ok(()),
                    Action::Submit(line) if input::is_quit(&line) => return Ok(()),
                    Action::Submit(line) => {
                        {
                            let mut m = lock(&shared.model);
                            if let Some(b) = &m.busy {
                                let b = b.clone();
                                m.log(LogKind::Event, format!("cancelling `{b}`"));
                            }
                            m.log(LogKind::Input, line.clone());
                        }
                        shared.pending.fetch_add(1, Ordering::SeqCst);
                        if tx.send(line).is_err() {
                            return Err("the bus thread has ended".into());
                        }
                    }
                    Action::None => {}
                },
                Event::Resize(..) => {}
                _ => {}
            }
            if !event::poll(Duration::ZERO).map_err(|e| format!("terminal: {e}"))? {
                break;
            }
        }
    }
}

/// The bus thread: owns the operator node, feeds the model, runs the typed lines.
fn bus_thread(
    spec: &str,
    shape: Shape,
    node: u8,
    config: Option<amb_controller::ControllerConfig>,
    shared: Arc<Shared>,
    rx: mpsc::Receiver<String>,
    ready: mpsc::Sender<Result<(), String>>,
) {
    let bus = match transport::open(spec, node) {
        Ok(b) => b,
        Err(e) => {
            let _ = ready.send(Err(e.to_string()));
            return;
        }
    };
    let _ = ready.send(Ok(()));
    let mut op = Operator::new(bus, shape, node);
    if let Some(c) = config {
        op.set_config(c);
    }
    {
        let tap = shared.clone();
        let cancel = shared.clone();
        op.set_hooks(Hooks {
            tap: Box::new(move |m| lock(&tap.model).update(m)),
            cancel: Box::new(move || {
                cancel.quit.load(Ordering::Relaxed) || cancel.pending.load(Ordering::SeqCst) > 0
            }),
        });
    }
    let mut last_error: Option<String> = None;
    while !shared.quit.load(Ordering::Relaxed) {
        match rx.try_recv() {
            Ok(line) => {
                shared.pending.fetch_sub(1, Ordering::SeqCst);
                run_line(&mut op, &shared, &line);
            }
            Err(mpsc::TryRecvError::Disconnected) => break,
            Err(mpsc::TryRecvError::Empty) => {
                if let Err(e) = op.listen(Duration::from_millis(20)) {
                    // A failing bus: say so once, retry gently.
                    if last_error.as_deref() != Some(e.as_str()) {
                        lock(&shared.model).log(LogKind::Error, format!("bus: {e}"));
                        last_error = Some(e);
                    }
                    std::thread::sleep(Duration::from_millis(200));
                }
            }
        }
    }
}

/// One typed line: parsed like an `amb operator` script and run step by step, each
/// answer into the log; stops at the first refusal, timeout or cancellation.
fn run_line<B: rig_io::Bus>(op: &mut Operator<B>, shared: &Shared, line: &str) {
    let steps = match parse_script(line) {
        Ok(s) => s,
        Err(e) => {
            lock(&shared.model).log(LogKind::Error, e);
            return;
        }
    };
    lock(&shared.model).busy = Some(line.to_string());
    for (i, s) in steps.iter().enumerate() {
        if shared.quit.load(Ordering::Relaxed) || shared.pending.load(Ordering::SeqCst) > 0 {
            lock(&shared.model).log(LogKind::Error, format!("`{line}`: cancelled"));
            break;
        }
        let r = op.run_step(i, s);
        let mut m = lock(&shared.model);
        match r {
            Ok(l) => m.log(LogKind::Ok, l),
            Err(StepError::Refused(l)) => {
                m.log(LogKind::Refused, l);
                break;
            }
            Err(StepError::Failed(e))
                if e == CANCELLED || e.ends_with(&format!(": {CANCELLED}")) =>
            {
                m.log(LogKind::Error, format!("`{line}`: cancelled"));
                break;
            }
            Err(StepError::Failed(e)) => {
                m.log(LogKind::Error, e);
                break;
            }
        }
    }
    lock(&shared.model).busy = None;
}
