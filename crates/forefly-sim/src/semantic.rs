//! Semantic classes of the world and their colours. The renderer shades the
//! class colour (or an object's own colour); the per-pixel class is also
//! returned, so an encoder can be pretrained on it for free.

/// What a pixel or an object is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum SemanticClass {
    /// Nothing within range.
    Sky = 0,
    /// Street surface.
    Street = 1,
    /// Sidewalk and plazas.
    Sidewalk = 2,
    /// Park lawn.
    Grass = 3,
    /// The river.
    Water = 4,
    /// A building.
    Building = 5,
    /// A tree (trunk and crown).
    Tree = 6,
    /// A car (landmark).
    Car = 7,
    /// A bus (landmark).
    Bus = 8,
    /// A tall tower (landmark).
    Tower = 9,
    /// A statue (landmark).
    Statue = 10,
    /// A tent (landmark).
    Tent = 11,
    /// A kiosk (landmark).
    Kiosk = 12,
}

impl SemanticClass {
    /// Number of classes (ids are `0..COUNT`).
    pub const COUNT: usize = 13;

    /// The landmark classes, which can be instruction targets.
    pub const LANDMARKS: [SemanticClass; 6] = [
        SemanticClass::Car,
        SemanticClass::Bus,
        SemanticClass::Tower,
        SemanticClass::Statue,
        SemanticClass::Tent,
        SemanticClass::Kiosk,
    ];

    /// The English noun.
    pub fn noun(self) -> &'static str {
        match self {
            SemanticClass::Sky => "sky",
            SemanticClass::Street => "street",
            SemanticClass::Sidewalk => "sidewalk",
            SemanticClass::Grass => "park",
            SemanticClass::Water => "river",
            SemanticClass::Building => "building",
            SemanticClass::Tree => "tree",
            SemanticClass::Car => "car",
            SemanticClass::Bus => "bus",
            SemanticClass::Tower => "tower",
            SemanticClass::Statue => "statue",
            SemanticClass::Tent => "tent",
            SemanticClass::Kiosk => "kiosk",
        }
    }

    /// The colour of surfaces of this class that have no colour of their own.
    pub fn base_colour(self) -> [u8; 3] {
        match self {
            SemanticClass::Sky => [150, 190, 235],
            SemanticClass::Street => [70, 70, 75],
            SemanticClass::Sidewalk => [165, 160, 150],
            SemanticClass::Grass => [80, 150, 70],
            SemanticClass::Water => [40, 90, 170],
            SemanticClass::Building => [180, 170, 160],
            SemanticClass::Tree => [40, 110, 40],
            _ => [200, 200, 200],
        }
    }
}

/// Target categories of training and of `seen`/`unseen_map` episodes.
pub const TRAIN_TARGETS: [SemanticClass; 3] =
    [SemanticClass::Car, SemanticClass::Bus, SemanticClass::Tent];
/// Target categories of `unseen_object` episodes (never targets in training).
pub const HELD_OUT_TARGETS: [SemanticClass; 2] = [SemanticClass::Statue, SemanticClass::Kiosk];

/// A named colour of a landmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NamedColour {
    /// English name.
    pub name: &'static str,
    /// RGB.
    pub rgb: [u8; 3],
}

/// The landmark palette.
pub const PALETTE: [NamedColour; 8] = [
    NamedColour {
        name: "red",
        rgb: [210, 40, 40],
    },
    NamedColour {
        name: "blue",
        rgb: [40, 70, 210],
    },
    NamedColour {
        name: "yellow",
        rgb: [230, 200, 40],
    },
    NamedColour {
        name: "white",
        rgb: [240, 240, 240],
    },
    NamedColour {
        name: "black",
        rgb: [25, 25, 25],
    },
    NamedColour {
        name: "orange",
        rgb: [235, 130, 30],
    },
    NamedColour {
        name: "purple",
        rgb: [140, 50, 170],
    },
    NamedColour {
        name: "grey",
        rgb: [128, 128, 128],
    },
];
