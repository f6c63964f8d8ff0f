//! Why a frame's measurement is incomplete or doubtful: the `flag` column.

/// Why a frame's measurement is incomplete (the `flag` column). The order
/// of the variants is the order the column lists them in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Flag {
    /// A row crosses the wire twice: the row-wise trace is not the centreline.
    Overhang,
    /// Some rows cross the wire too obliquely to trace: the centreline has holes.
    TooOblique,
    /// The wire touches a view's side: part of it is out of sight.
    LeavesRoi,
    /// No wire connected to the nozzle in some view.
    NoWire,
    /// An all-white or all-black view.
    Unusable,
    /// The frame's file cannot be read or decoded (a truncated PNG, a FIFO).
    Corrupt,
    /// No DAQ sample near the frame's time.
    NoForce,
    /// A view was measured but has too few rows for one mode (set by the fit).
    TooShort,
    /// A view's fit at the most modes allowed leaves residuals well above
    /// the run's typical ones: the shape is beyond the mode basis, and its
    /// energy may be off (set by the fit; the energy is kept).
    BasisLimited,
}

impl Flag {
    /// The flag's name in the `flag` column.
    pub fn name(self) -> &'static str {
        match self {
            Flag::Overhang => "overhang",
            Flag::TooOblique => "flat_wire",
            Flag::LeavesRoi => "leaves_roi",
            Flag::NoWire => "no_wire",
            Flag::Unusable => "unusable_frame",
            Flag::NoForce => "no_force",
            Flag::TooShort => "too_short",
            Flag::BasisLimited => "basis_limited",
            Flag::Corrupt => "corrupt_frame",
        }
    }

    /// Whether the flag leaves the frame without a trustworthy shape: no
    /// length, no mode fit, no energy.
    pub fn spoils_shape(self) -> bool {
        matches!(
            self,
            Flag::Overhang
                | Flag::TooOblique
                | Flag::LeavesRoi
                | Flag::Unusable
                | Flag::NoWire
                | Flag::Corrupt
        )
    }
}

/// Flags as the `flag` column writes them: names joined by `;`.
pub fn flag_text(flags: impl IntoIterator<Item = Flag>) -> String {
    flags
        .into_iter()
        .map(Flag::name)
        .collect::<Vec<_>>()
        .join(";")
}
