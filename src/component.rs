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
    /// Every component, in the command line's order.
    pub const ALL: [Component; 6] = [
        Component::Total,
        Component::Sun,
        Component::Sky,
        Component::Direct,
        Component::Indirect,
        Component::Neighbours,
    ];

    /// Its name on the command line, in reports and in file names (as serialised).
    pub const fn name(self) -> &'static str {
        match self {
            Component::Total => "total",
            Component::Sun => "sun",
            Component::Sky => "sky",
            Component::Direct => "direct",
            Component::Indirect => "indirect",
            Component::Neighbours => "neighbours",
        }
    }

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

#[cfg(test)]
mod tests {
    use super::Component;

    /// The name is the serialised form (one table, checked against serde's).
    #[test]
    fn a_components_name_is_its_serialised_form() {
        for c in Component::ALL {
            let json = serde_json::to_string(&c).expect("serialise");
            assert_eq!(json, format!("\"{}\"", c.name()));
        }
    }
}
