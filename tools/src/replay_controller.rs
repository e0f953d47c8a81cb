//! `amb replay FILE --controller RIG`: the regression tool for controller changes. The
//! recorded inputs of every cycle (sensor readings with their validity, speed, the
//! operator commands received before the step) go through a controller built from the
//! rig file by this build, and its current commands, enable masks and states are
//! compared with the recorded ones.
//!
//! A record made at the loop rate from cycle 0 (the pretrigger window reaches back to
//! the start) holds every input the recording controller had, so the same build gives
//! identical outputs to the bit. A decimated record, one that starts later (the
//! controller starts landed, not where the recording one was), or a changed controller
//! gives a report of the first and the largest differences.
//!
//! The replay drives the same controller side ([`ControllerSide::step`]) that every
//! live link drives, so what is compared is exactly what would have run.

use crate::cosim::controller_side::{ControllerSide, ControllerSideConfig};
use amb_controller::{ControllerConfig, SensorSample};
use rig_io::convert;
use rig_io::recorder::replay::Replay;
use serde::Serialize;

/// One difference between a recorded and a replayed output.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Difference {
    pub cycle: u64,
    pub t_s: f64,
    /// `current <axis>`, `enable mask` or `state`.
    pub what: String,
    pub recorded: String,
    pub replayed: String,
    /// |recorded − replayed| for currents, A (0 otherwise).
    pub magnitude: f64,
}

/// What a replay through the controller found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DiffReport {
    pub cycles: usize,
    pub first_cycle: u64,
    pub last_cycle: u64,
    /// Cycles missing between the first and the last (decimation or loss).
    pub gaps: u64,
    pub commands_replayed: usize,
    /// Accepted live tuning changes applied again at their cycles.
    pub tunes_replayed: usize,
    /// Excitations started again at their cycles.
    pub excitations_replayed: usize,
    /// Cycles whose current commands all match to the bit.
    pub identical_cycles: usize,
    pub current_differences: usize,
    pub state_differences: usize,
    pub largest_current_difference_a: f64,
    pub first: Option<Difference>,
    pub largest: Option<Difference>,
    /// A command the recording controller accepted and this one refused (or the other
    /// way round), first one.
    pub first_command_mismatch: Option<Difference>,
    pub identical: bool,
}

/// Replay `rec` through a controller built from `ctrl`.
pub fn diff(rec: &Replay, ctrl: &ControllerConfig) -> Result<DiffReport, String> {
    // The controller side of the co-simulation cycle, driven by the record's inputs
    // instead of frames (no scenario: the record's operator commands are the inputs).
    let mut c = ControllerSide::new(ctrl, None, ControllerSideConfig::default())
        .map_err(|e| e.to_string())?;
    let Some(first) = rec.samples.first() else {
        return Err("the record has no samples".into());
    };
    let last = rec.samples.last().map(|s| s.cycle).unwrap_or(first.cycle);
    let mut r = DiffReport {
        cycles: rec.samples.len(),
        first_cycle: first.cycle,
        last_cycle: last,
        gaps: (last.saturating_sub(first.cycle).saturating_add(1))
            .saturating_sub(rec.samples.len() as u64),
        commands_replayed: 0,
        tunes_replayed: 0,
        excitations_replayed: 0,
        identical_cycles: 0,
        current_differences: 0,
        state_differences: 0,
        largest_current_difference_a: 0.0,
        first: None,
        largest: None,
        first_command_mismatch: None,
        identical: false,
    };
    let axis_name = |k: usize| {
        rec.axes
            .get(k)
            .cloned()
            .unwrap_or_else(|| format!("axis {k}"))
    };
    for s in &rec.samples {
        for cr in &s.commands {
            let cmd = cr.command()?;
            let ok = c.command(cmd).is_ok();
            r.commands_replayed += 1;
            if ok != cr.accepted && r.first_command_mismatch.is_none() {
                let word = |a: bool| if a { "accepted" } else { "refused" };
                r.first_command_mismatch = Some(Difference {
                    cycle: s.cycle,
                    t_s: s.time_s,
                    what: format!("command {}", cr.command),
                    recorded: word(cr.accepted).into(),
                    replayed: word(ok).into(),
                    magnitude: 0.0,
                });
            }
        }
        // Live changes: an accepted one takes effect with this cycle's step, as it did
        // in the recording controller (its set rebuilt from the change, not judged
        // again); a refused one changed nothing.
        for t in s.tunes.iter().filter(|t| t.accepted) {
            let change = t.change()?;
            c.apply_recorded(&change)
                .map_err(|e| format!("tuning change `{}` at cycle {}: {e}", t.change, s.cycle))?;
            r.tunes_replayed += 1;
        }
        // An excitation started before this cycle's step, as in the recording run.
        if let Some(spec) = s.excitation.as_ref().and_then(|x| x.start) {
            c.start_excitation(spec).map_err(|e| {
                format!(
                    "excitation at cycle {}: the replayed controller refused it: {e}",
                    s.cycle
                )
            })?;
            r.excitations_replayed += 1;
        }
        let mut input = SensorSample::new(s.cycle as u32, s.time_s);
        for j in 0..s.planes.min(input.radial_m.len()) {
            for k in 0..2 {
                input.radial_m[j][k] = s.sensor_m[2 * j + k];
                input.radial_valid[j][k] = s.radial_valid(j, k);
            }
        }
        input.axial_m = s.axial_m;
        input.axial_valid = s.axial_valid();
        input.speed_rad_s = s.speed_rad_s;
        input.speed_valid = s.speed_valid();
        // The bus-fault input the recording controller had (its link's bus health as
        // the rig's `[bus.faults]` judged it).
        c.set_bus_fault(s.bus_fault);
        let out = c.step(&input);
        let mut same = true;
        let n = s.current_cmd_a.len().min(out.current_a.len());
        for k in 0..n {
            let (a, b) = (s.current_cmd_a[k], out.current_a[k]);
            if a.to_bits() != b.to_bits() {
                same = false;
                r.current_differences += 1;
                let d = Difference {
                    cycle: s.cycle,
                    t_s: s.time_s,
                    what: format!("current {}", axis_name(k)),
                    recorded: format!("{a:?} A"),
                    replayed: format!("{b:?} A"),
                    magnitude: (a - b).abs(),
                };
                if r.first.is_none() {
                    r.first = Some(d.clone());
                }
                if d.magnitude > r.largest_current_difference_a || d.magnitude.is_nan() {
                    r.largest_current_difference_a = d.magnitude;
                    r.largest = Some(d);
                }
            }
        }
        if let Some((state, mask)) = &s.state {
            let (st, m) = (
                convert::state_name(convert::state_code(out.state)),
                out.enable_mask.0,
            );
            if st != state || m != *mask {
                same = false;
                r.state_differences += 1;
                if r.first.is_none() {
                    r.first = Some(Difference {
                        cycle: s.cycle,
                        t_s: s.time_s,
                        what: "state / enable mask".into(),
                        recorded: format!("{state} / {mask:#04x}"),
                        replayed: format!("{st} / {m:#04x}"),
                        magnitude: 0.0,
                    });
                }
            }
        }
        if same {
            r.identical_cycles += 1;
        }
    }
    r.identical = r.identical_cycles == r.cycles && r.first_command_mismatch.is_none();
    Ok(r)
}

impl DiffReport {
    /// The report for people.
    pub fn text(&self) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        let _ = writeln!(
            o,
            "replayed cycles {}..{} ({} samples, {} missing in between, {} commands, {} tuning changes): {}",
            self.first_cycle,
            self.last_cycle,
            self.cycles,
            self.gaps,
            self.commands_replayed,
            self.tunes_replayed,
            if self.identical {
                "identical to the recorded commands".to_string()
            } else {
                format!(
                    "{} of {} cycles identical, {} current and {} state differences",
                    self.identical_cycles,
                    self.cycles,
                    self.current_differences,
                    self.state_differences
                )
            }
        );
        if self.gaps > 0 || self.first_cycle > 0 {
            let _ = writeln!(
                o,
                "  note: bit-identity needs a record at the loop rate from cycle 0 (this one {}{})",
                if self.first_cycle > 0 {
                    format!("starts at cycle {}", self.first_cycle)
                } else {
                    "starts at cycle 0".into()
                },
                if self.gaps > 0 { ", with gaps" } else { "" }
            );
        }
        for (k, d) in [
            ("first difference", &self.first),
            ("largest difference", &self.largest),
            ("command outcome differs", &self.first_command_mismatch),
        ] {
            if let Some(d) = d {
                let _ = writeln!(
                    o,
                    "  {k}: cycle {} (t = {:.6} s) {}: recorded {}, replayed {}",
                    d.cycle, d.t_s, d.what, d.recorded, d.replayed
                );
            }
        }
        o
    }
}
