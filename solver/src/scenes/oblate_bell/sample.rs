//! What a bell job samples: the nodes it measures ([`BellNodes`]), one sample of the
//! bell's state ([`BellSample`]) and its columns, and the whole bell's positions, which a
//! mirror box rebuilds ([`WholePositions`]).

use serde::{Deserialize, Serialize};

/// Which nodes the measurements use.
#[derive(Clone, Debug)]
pub struct BellNodes {
    /// Margin nodes (reference height above the tip below `d`).
    pub margin: Vec<u32>,
    /// The apex node on the exumbrella.
    pub apex: u32,
    /// Margin nodes within 30° of the side where the turning wave starts (ϑ = 0, +x, the
    /// inside of the turn) and of the opposite side (ϑ = π, −x, the outside).
    pub sides: [Vec<u32>; 2],
    /// Reference positions relative to the bell centre.
    pub reference: Vec<[f64; 3]>,
}

/// One sample of the bell's state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BellSample {
    /// Time.
    pub t: f64,
    /// Circumferential mean of the margin nodes' distance from the bell axis.
    pub margin_radius: f64,
    /// Apex height.
    pub apex_z: f64,
    /// Solid volume over its reference value.
    pub volume_ratio: f64,
    /// Mean tension applied on the margin.
    pub margin_tension: f64,
    /// Tilt of the bell axis (margin centroid → apex) from +z toward +x, degrees.
    pub tilt_deg: f64,
    /// Angle above horizontal, in the x–z plane, of the line from the outside of the turn
    /// to the inside (mean positions of the margin within 30° of ϑ = π and of ϑ = 0),
    /// degrees: the seed's "vertical offset" of the inside and outside of the turn.
    pub offset_deg: f64,
}

/// Columns of a bell job's time series, the order of [`BellSample::row`].
pub const SAMPLE_COLUMNS: [&str; 7] = [
    "t",
    "margin_radius",
    "apex_z",
    "volume_ratio",
    "margin_tension",
    "tilt_deg",
    "offset_deg",
];

impl BellSample {
    /// The sample as a row of [`SAMPLE_COLUMNS`].
    pub fn row(&self) -> [f64; 7] {
        [
            self.t,
            self.margin_radius,
            self.apex_z,
            self.volume_ratio,
            self.margin_tension,
            self.tilt_deg,
            self.offset_deg,
        ]
    }
}

/// The whole bell's node positions
/// ([`OblateBellRun::whole_positions`](super::run::OblateBellRun::whole_positions)).
pub enum WholePositions<'a> {
    /// A whole box: the simulated positions themselves.
    Simulated(&'a [[f64; 3]]),
    /// A mirror box: rebuilt from the part by reflection.
    Reflected(std::cell::Ref<'a, Vec<[f64; 3]>>),
}

impl std::ops::Deref for WholePositions<'_> {
    type Target = [[f64; 3]];

    fn deref(&self) -> &[[f64; 3]] {
        match self {
            WholePositions::Simulated(x) => x,
            WholePositions::Reflected(b) => b,
        }
    }
}
