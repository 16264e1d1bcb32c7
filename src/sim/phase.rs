//! The protocol: its phases and the stage that checks the stopping rule.

use super::{SeriesRow, Simulation};
use crate::case::{ProtocolSpec, WallSpec};

/// Phase of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Plain dynamics.
    Dynamics,
    /// Compacting (with the compaction friction, if one is set).
    Compacting,
    /// Re-equilibrating after the grains' own friction was restored.
    Restoring,
    /// The protocol's goal is reached.
    Done,
}

impl Phase {
    /// Code stored in checkpoints.
    pub fn code(self) -> u64 {
        match self {
            Phase::Dynamics => 0,
            Phase::Compacting => 1,
            Phase::Restoring => 2,
            Phase::Done => 3,
        }
    }

    pub fn from_code(c: u64) -> Option<Phase> {
        [Phase::Dynamics, Phase::Compacting, Phase::Restoring, Phase::Done].get(c as usize).copied()
    }

    pub fn name(self) -> &'static str {
        match self {
            Phase::Dynamics => "dynamics",
            Phase::Compacting => "compacting",
            Phase::Restoring => "restoring friction",
            Phase::Done => "done",
        }
    }

    /// The first phase of a procedure.
    pub fn first(p: &ProtocolSpec) -> Phase {
        match p {
            ProtocolSpec::Dynamics { .. } => Phase::Dynamics,
            ProtocolSpec::Compaction { .. } => Phase::Compacting,
        }
    }
}

/// The protocol stage: every `check_every` steps, whether the phase's goal is met (servo walls at
/// their stress, unbalanced force low), and if so the next phase.
#[derive(Debug, Clone)]
pub struct ProtocolStage {
    check_every: u64,
    stress_tolerance: f64,
    unbalanced_tolerance: f64,
    /// The step at which each phase ended.
    pub phase_ends: Vec<(Phase, u64)>,
}

impl ProtocolStage {
    pub fn new(p: &ProtocolSpec) -> Self {
        let (check_every, stress_tolerance, unbalanced_tolerance) = match *p {
            ProtocolSpec::Compaction { check_interval, stress_tolerance, unbalanced_tolerance, .. } => {
                (check_interval, stress_tolerance, unbalanced_tolerance)
            }
            ProtocolSpec::Dynamics { .. } => (u64::MAX, 0.0, 0.0),
        };
        Self { check_every, stress_tolerance, unbalanced_tolerance, phase_ends: Vec::new() }
    }

    /// Whether the rule is checked after `step` (it then needs a measurement).
    pub fn due(&self, step: u64) -> bool {
        step % self.check_every == 0
    }

    /// Checks the goal on `row` (this step's measurement, present when [`Self::due`]) and moves
    /// `sim` to the next phase when it is met.
    pub fn run(&mut self, sim: &mut Simulation, row: Option<&SeriesRow>) {
        let Some(row) = row.filter(|_| self.due(sim.step)) else { return };
        if self.goal_met(sim, row) {
            self.phase_ends.push((sim.phase, sim.step));
            sim.advance_phase();
        }
    }

    fn goal_met(&self, sim: &Simulation, row: &SeriesRow) -> bool {
        match sim.phase {
            Phase::Compacting | Phase::Restoring => {
                let servo_ok = (0..6).all(|k| match sim.walls.mode[k] {
                    WallSpec::Servo { stress } => ((row.wall_stress[k] - stress) / stress).abs() < self.stress_tolerance,
                    _ => true,
                });
                servo_ok && row.unbalanced < self.unbalanced_tolerance
            }
            Phase::Dynamics | Phase::Done => false,
        }
    }
}
