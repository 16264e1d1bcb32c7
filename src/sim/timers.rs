//! The stages of the time loop and one timer table for all of them.

use serde::ser::SerializeMap;

/// A stage of the time loop, in the order the loop runs them (the paper's Fig. 2: grain motion, pore
/// geometry, flow; then what the run writes and decides).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum StageId {
    /// One DEM step of the grains (stage 1 of Fig. 2).
    Dem,
    /// Growth of the grains over the coming DEM step (stage 4 of Fig. 2, Eq. 12).
    Growth,
    /// The update of the cell, unit and throat geometry for the moved and grown grains, with the
    /// water the grains take from the cells (stage 2 of a coupled step).
    Geometry,
    /// A new triangulation and pore units when the kept one stops being regular, with the remap of
    /// the water onto them.
    Retriangulation,
    /// One step of the two-phase flow on the pore units (stage 3; the pore-unit assembly is built
    /// when the run starts), or the whole quasi-static drainage.
    Flow,
    /// The pore-unit assembly of the current packing (stage 2).
    PoreAssembly,
    /// The saturated pressure solve on the pore units (stage 3, single phase).
    SaturatedFlow,
    /// Time-series rows and snapshots.
    Output,
    /// Progress lines on rank 0.
    Progress,
    /// Restartable checkpoints.
    Checkpoint,
    /// The protocol's stopping rule and phase changes.
    Protocol,
}

impl StageId {
    /// Every stage, in loop order.
    pub const ALL: [StageId; 11] = [
        StageId::Growth,
        StageId::Dem,
        StageId::Geometry,
        StageId::Retriangulation,
        StageId::Flow,
        StageId::PoreAssembly,
        StageId::SaturatedFlow,
        StageId::Output,
        StageId::Progress,
        StageId::Checkpoint,
        StageId::Protocol,
    ];

    /// The name in `summary.json` and in `--timings`.
    pub fn name(self) -> &'static str {
        match self {
            StageId::Dem => "dem",
            StageId::Growth => "growth",
            StageId::Flow => "flow",
            StageId::Geometry => "geometry",
            StageId::Retriangulation => "retriangulation",
            StageId::PoreAssembly => "pore_assembly",
            StageId::SaturatedFlow => "saturated_flow",
            StageId::Output => "output",
            StageId::Progress => "progress",
            StageId::Checkpoint => "checkpoint",
            StageId::Protocol => "protocol",
        }
    }
}

/// Wall-clock seconds spent in each stage, and how often it ran.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Timers {
    seconds: [f64; StageId::ALL.len()],
    calls: [u64; StageId::ALL.len()],
}

impl Timers {
    /// Adds `s` seconds to `stage`.
    pub fn add(&mut self, stage: StageId, s: f64) {
        self.seconds[stage as usize] += s;
        self.calls[stage as usize] += 1;
    }

    /// Seconds spent in `stage`.
    pub fn seconds(&self, stage: StageId) -> f64 {
        self.seconds[stage as usize]
    }

    /// Times `f` as `stage`.
    pub fn time<T>(&mut self, stage: StageId, f: impl FnOnce() -> T) -> T {
        let t = std::time::Instant::now();
        let out = f();
        self.add(stage, t.elapsed().as_secs_f64());
        out
    }
}

impl serde::Serialize for Timers {
    /// `{stage: seconds}` for the stages that ran.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let ran: Vec<StageId> = StageId::ALL.into_iter().filter(|&id| self.calls[id as usize] > 0).collect();
        let mut m = s.serialize_map(Some(ran.len()))?;
        for id in ran {
            m.serialize_entry(id.name(), &self.seconds[id as usize])?;
        }
        m.end()
    }
}
