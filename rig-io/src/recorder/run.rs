//! The recorder at run time: the loop hands every cycle over (decimated to the record
//! rate, events carried to the next recorded sample so that a drop between two samples
//! is never lost) and a writer thread turns triggers into files.
//!
//! The loop side (`Recorder::push`) never blocks, locks or allocates: when the writer
//! cannot keep up the ring overflows and `status()` says so; when a file cannot be
//! written (disk full) the error is counted and the loop goes on.

use super::handoff::{handoff, Consumer, Producer};
use super::mcap_out::{McapRecorder, RecordInfo};
use super::sample::{RecordSample, EV_ALARM, EV_DROP, TRUTH_BEARINGS};
use super::store::Store;
use super::window::{TriggerCause, Window, WindowConfig};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Recorder settings (`amb controller --record DIR …`).
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    pub dir: PathBuf,
    pub window: WindowConfig,
    /// Records kept in `dir` (the oldest go).
    pub keep: usize,
    /// A levitated rotor further than this from the setpoint on any enabled axis is a
    /// delevitation (m).
    pub delevitation_m: f64,
    /// "Stopped" (until-stopped mode): landed and slower than this, rad/s.
    pub stopped_below_rad_s: f64,
    /// Start a record with the first sample (cause `start`): a run that begins with
    /// the rotor already released, as the drop simulations of 000_… section 7 do.
    pub trigger_at_start: bool,
    /// Told (drop number, file) of each record once it is complete and closed, from
    /// the writer thread: how a tool downstream (the bearing logbook) takes each drop
    /// as it lands. A receiver that went away is ignored.
    pub notify: Option<std::sync::mpsc::Sender<(u64, PathBuf)>>,
}

/// Shared counters (atomics: the loop may read them every cycle).
#[derive(Debug, Default)]
pub struct RecorderStatus {
    pub overflows: AtomicU64,
    pub write_errors: AtomicU64,
    pub records: AtomicU64,
}

/// What the writer did, at the end.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RecorderSummary {
    /// (drop number, file, samples, end reason).
    pub records: Vec<(u64, String, u64, String)>,
    pub removed_by_retention: Vec<u64>,
    pub overflows: u64,
    pub write_errors: u64,
    pub errors: Vec<String>,
}

/// The loop's handle.
pub struct Recorder {
    tx: Producer<RecordSample>,
    /// A cycle is recorded when its number is a multiple of this.
    every: u64,
    carried: (u8, u8),
    /// Commands and tuning changes of skipped cycles (only `commands`, `tunes` and
    /// their lost counts are used).
    carried_commands: RecordSample,
    /// Largest truth peak force per bearing over the cycles since the last recorded
    /// one: a decimated record keeps every impact's peak.
    carried_peak_n: [f64; TRUTH_BEARINGS],
    stop: Arc<AtomicBool>,
    status: Arc<RecorderStatus>,
    thread: Option<JoinHandle<RecorderSummary>>,
}

impl Recorder {
    /// Start the writer thread. `loop_rate_hz` must be a multiple of the record rate.
    pub fn start(cfg: RecorderConfig, info: RecordInfo) -> Result<Recorder, String> {
        cfg.window.validate()?;
        if cfg.window.sample_rate_hz > info.loop_rate_hz {
            return Err(format!(
                "record rate {} Hz above the loop rate {} Hz",
                cfg.window.sample_rate_hz, info.loop_rate_hz
            ));
        }
        // Records are uniformly sampled: every k-th loop cycle, k = loop rate / record
        // rate an integer. A record holds the controller's own samples (the inputs an
        // exact replay needs), so it is decimated, not resampled: nothing filters above
        // its Nyquist frequency, and a tone above it shows at its alias (test
        // `record_sampling`); record at the loop rate for spectra up to its Nyquist.
        let k = info.loop_rate_hz / cfg.window.sample_rate_hz;
        if (k - k.round()).abs() > 1e-9 * k {
            let divisors: Vec<String> = (1..=8)
                .map(|d| info.loop_rate_hz / d as f64)
                .filter(|r| *r >= 1750.0)
                .map(|r| format!("{r}"))
                .collect();
            return Err(format!(
                "record rate {} Hz does not divide the loop rate {} Hz: records are uniformly sampled, every k-th cycle (rates from 1750 Hz up: {} Hz)",
                cfg.window.sample_rate_hz,
                info.loop_rate_hz,
                divisors.join(", ")
            ));
        }
        let every = k.round().max(1.0) as u64;
        let store = Store::open(&cfg.dir, cfg.keep)?;
        store.counter()?;
        let window = Window::new(cfg.window)?;
        // Two seconds of records in flight.
        let (tx, rx) = handoff::<RecordSample>((2.0 * cfg.window.sample_rate_hz) as usize);
        let stop = Arc::new(AtomicBool::new(false));
        let status = Arc::new(RecorderStatus::default());
        let (s2, st2) = (stop.clone(), status.clone());
        let sink = McapRecorder::new(info);
        let thread = std::thread::Builder::new()
            .name("amb-recorder".into())
            .spawn(move || writer(rx, window, sink, store, cfg, s2, st2))
            .map_err(|e| format!("cannot start the recorder thread: {e}"))?;
        Ok(Recorder {
            tx,
            every,
            carried: (0, 0),
            carried_commands: RecordSample::default(),
            carried_peak_n: [0.0; TRUTH_BEARINGS],
            stop,
            status,
            thread: Some(thread),
        })
    }

    /// One cycle of the loop (allocation- and lock-free); when the ring is full the
    /// sample is dropped and counted.
    pub fn push(&mut self, s: &RecordSample) {
        if !self.offer(s) {
            self.status.overflows.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// As `push`, but a full ring is reported (`false`) instead of counted, and the
    /// sample's events stay carried: for benchmarks that wait for the writer.
    pub fn offer(&mut self, s: &RecordSample) -> bool {
        let Some(r) = self.carry(s) else {
            return true;
        };
        if !self.tx.push(&r) {
            // Not taken: what `carry` folded in stays carried, once.
            self.carried = (r.events, r.alarm_raised);
            self.carried_commands.commands = r.commands;
            self.carried_commands.commands_lost = r.commands_lost;
            self.carried_commands.tunes = r.tunes;
            self.carried_commands.tunes_lost = r.tunes_lost;
            self.carried_commands.excitation_start = r.excitation_start;
            if let Some(t) = &r.truth {
                for (c, b) in self.carried_peak_n.iter_mut().zip(t) {
                    *c = b.peak_force_n;
                }
            }
            return false;
        }
        true
    }

    /// As `push`, but waits for the writer instead of dropping the sample: for loops
    /// paced by a simulation rather than a clock (lockstep, in-process), where waiting
    /// costs wall time and nothing else.
    pub fn push_waiting(&mut self, s: &RecordSample) {
        let Some(r) = self.carry(s) else {
            return;
        };
        while !self.tx.push(&r) {
            std::thread::yield_now();
        }
    }

    /// Fold `s`'s events and commands into what is carried; the sample to hand over
    /// when this cycle is recorded (the carried state then starts afresh).
    fn carry(&mut self, s: &RecordSample) -> Option<RecordSample> {
        self.carried.0 |= s.events;
        self.carried.1 |= s.alarm_raised;
        // Commands of a skipped cycle go with the next recorded sample: a decimated
        // record still holds every operator input (at the cycle it was recorded).
        for (c, ok) in s.commands.iter().flatten() {
            self.carried_commands.add_command(*c, *ok);
        }
        self.carried_commands.commands_lost = self
            .carried_commands
            .commands_lost
            .saturating_add(s.commands_lost);
        for t in s.tunes.iter().flatten() {
            self.carried_commands.add_tune(*t);
        }
        self.carried_commands.tunes_lost = self
            .carried_commands
            .tunes_lost
            .saturating_add(s.tunes_lost);
        // An excitation's start likewise (its values are per cycle, recorded or not).
        if s.excitation_start.is_some() {
            self.carried_commands.excitation_start = s.excitation_start;
        }
        if let Some(t) = &s.truth {
            for (c, b) in self.carried_peak_n.iter_mut().zip(t) {
                *c = c.max(b.peak_force_n);
            }
        }
        if !s.cycle.is_multiple_of(self.every) {
            return None;
        }
        let mut r = *s;
        if let Some(t) = &mut r.truth {
            for (b, c) in t.iter_mut().zip(self.carried_peak_n.iter_mut()) {
                b.peak_force_n = *c;
                *c = 0.0;
            }
        }
        r.events = self.carried.0;
        r.alarm_raised = self.carried.1;
        r.commands = self.carried_commands.commands;
        r.commands_lost = self.carried_commands.commands_lost;
        r.tunes = self.carried_commands.tunes;
        r.tunes_lost = self.carried_commands.tunes_lost;
        r.excitation_start = self.carried_commands.excitation_start;
        self.carried = (0, 0);
        self.carried_commands = RecordSample::default();
        Some(r)
    }

    pub fn status(&self) -> &RecorderStatus {
        &self.status
    }

    /// Close the running record and wait for the writer.
    pub fn finish(mut self) -> RecorderSummary {
        self.stop.store(true, Ordering::SeqCst);
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(s)) => s,
            _ => RecorderSummary {
                records: Vec::new(),
                removed_by_retention: Vec::new(),
                overflows: self.status.overflows.load(Ordering::Relaxed),
                write_errors: 1,
                errors: vec!["the recorder thread panicked".into()],
            },
        }
    }
}

/// A recorder dropped without [`Recorder::finish`] (a run that ended in an error)
/// still stops its writer, which closes the open record and drops its `notify`
/// sender, so that whoever listens is not left waiting.
impl Drop for Recorder {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn note_error(status: &RecorderStatus, e: String, errors: &mut Vec<String>) {
    status.write_errors.fetch_add(1, Ordering::Relaxed);
    if errors.len() < 20 {
        errors.push(e);
    }
}

/// After the window took a sample: count its error, and when a record was finished,
/// count it, tell `notify` and apply the retention limit.
#[allow(clippy::too_many_arguments)]
fn after_step(
    r: Result<(), String>,
    done_before: usize,
    sink: &McapRecorder,
    store: &Store,
    status: &RecorderStatus,
    notify: Option<&std::sync::mpsc::Sender<(u64, PathBuf)>>,
    removed: &mut Vec<u64>,
    errors: &mut Vec<String>,
) {
    if let Err(e) = r {
        note_error(status, e, errors);
    }
    if sink.finished.len() > done_before {
        status.records.fetch_add(1, Ordering::Relaxed);
        if let (Some(tx), Some((n, path, _, _))) = (notify, sink.finished.last()) {
            let _ = tx.send((*n, path.clone()));
        }
        match store.enforce_retention() {
            Ok(g) => removed.extend(g),
            Err(e) => note_error(status, e, errors),
        }
    }
}

fn writer(
    mut rx: Consumer<RecordSample>,
    mut window: Window<RecordSample>,
    mut sink: McapRecorder,
    store: Store,
    cfg: RecorderConfig,
    stop: Arc<AtomicBool>,
    status: Arc<RecorderStatus>,
) -> RecorderSummary {
    let mut errors: Vec<String> = Vec::new();
    let mut removed = Vec::new();
    let mut prev: Option<RecordSample> = None;
    let fail = |e: String, errors: &mut Vec<String>| note_error(&status, e, errors);
    loop {
        let Some(s) = rx.pop() else {
            if stop.load(Ordering::SeqCst) && rx.is_empty() {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
            continue;
        };
        let trigger = if prev.is_none() && cfg.trigger_at_start {
            Some(TriggerCause::Start)
        } else if s.events & EV_DROP != 0 {
            Some(TriggerCause::Drop)
        } else if s.events & EV_ALARM != 0 {
            Some(TriggerCause::Alarm(s.alarm_raised))
        } else if prev.is_some_and(|p| matches!(p.state, 2 | 3))
            && matches!(s.state, 2 | 3)
            && (0..s.position_m.len()).any(|k| {
                s.enable_mask & (1 << k) != 0 && s.position_m[k].abs() > cfg.delevitation_m
            })
        {
            Some(TriggerCause::Delevitation)
        } else {
            None
        };
        prev = Some(s);
        if trigger.is_some() && !window.recording() {
            match store.next_record() {
                Ok((n, p)) => sink.set_next(n, &p),
                Err(e) => fail(e, &mut errors),
            }
        }
        let stopped = s.state == 0 && s.speed_rad_s.abs() < cfg.stopped_below_rad_s;
        let done_before = sink.finished.len();
        let r = window.push(s, trigger, stopped, &mut sink);
        after_step(
            r,
            done_before,
            &sink,
            &store,
            &status,
            cfg.notify.as_ref(),
            &mut removed,
            &mut errors,
        );
    }
    let done_before = sink.finished.len();
    let r = window.close("the run ended", &mut sink);
    after_step(
        r,
        done_before,
        &sink,
        &store,
        &status,
        cfg.notify.as_ref(),
        &mut removed,
        &mut errors,
    );
    RecorderSummary {
        records: sink
            .finished
            .iter()
            .map(|(n, p, k, r)| (*n, p.display().to_string(), *k, r.clone()))
            .collect(),
        removed_by_retention: removed,
        overflows: status.overflows.load(Ordering::Relaxed),
        write_errors: status.write_errors.load(Ordering::Relaxed),
        errors,
    }
}
