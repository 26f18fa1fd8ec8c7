//! Which light an image shows (docs/lighting.md "Components"): one type for the rasteriser, the
//! path tracer, the metrics and the command line (whose flags map onto it, `src/cli`).

/// A light component of an image, or the exchange's false-colour view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Component {
    Total,
    Sun,
    Sky,
    Direct,
    Indirect,
    /// False colour of the neighbours each leaf gathers from (a view, not light; PNG only).
    Neighbours,
}

impl Component {
    /// Bit 0 sun, bit 1 sky, bit 2 indirect.
    pub fn mask(self) -> u32 {
        match self {
            Component::Total => 7,
            Component::Sun => 1,
            Component::Sky => 2,
            Component::Direct => 3,
            Component::Indirect | Component::Neighbours => 4,
        }
    }
}
