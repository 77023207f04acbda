//! What a pixel shows: the instance label image of a rendered view.
//!
//! Encoded as `u32` per pixel (see [`Label::to_u32`]): small codes for the organ classes
//! and `TOMATO_BASE + track_id` for an annotated (main-plant) tomato.

/// The content of one pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Label {
    /// The ray hit nothing (greenhouse far field).
    Nothing,
    /// Ground foil, rockwool, twine.
    Scenery,
    /// A leaflet of the main plant.
    Leaf,
    /// Stem, petiole, rachis, peduncle, pedicel or calyx of the main plant.
    Stem,
    /// Any organ of a background plant except its fruit.
    BackgroundPlant,
    /// A tomato of a background plant (not annotated).
    BackgroundTomato,
    /// A main-plant tomato with this track id (>= 1).
    Tomato(u32),
}

/// Codes of tomatoes start here: `code = TOMATO_BASE + track_id`.
pub const TOMATO_BASE: u32 = 1000;

impl Label {
    pub fn to_u32(self) -> u32 {
        match self {
            Label::Nothing => 0,
            Label::Scenery => 1,
            Label::Leaf => 2,
            Label::Stem => 3,
            Label::BackgroundPlant => 4,
            Label::BackgroundTomato => 5,
            Label::Tomato(id) => TOMATO_BASE + id,
        }
    }

    /// Inverse of [`Label::to_u32`]; `None` for unused codes.
    pub fn from_u32(code: u32) -> Option<Label> {
        Some(match code {
            0 => Label::Nothing,
            1 => Label::Scenery,
            2 => Label::Leaf,
            3 => Label::Stem,
            4 => Label::BackgroundPlant,
            5 => Label::BackgroundTomato,
            c if c > TOMATO_BASE => Label::Tomato(c - TOMATO_BASE),
            _ => return None,
        })
    }

    /// The track id when this is an annotated tomato.
    pub fn track_id(self) -> Option<u32> {
        match self {
            Label::Tomato(id) => Some(id),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for l in [
            Label::Nothing,
            Label::Scenery,
            Label::Leaf,
            Label::Stem,
            Label::BackgroundPlant,
            Label::BackgroundTomato,
            Label::Tomato(1),
            Label::Tomato(77),
        ] {
            assert_eq!(Label::from_u32(l.to_u32()), Some(l));
        }
        assert_eq!(Label::from_u32(999), None);
    }
}
