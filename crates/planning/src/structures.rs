//! The structures a cochlear channel passes between, by name, with the clinical minimum
//! distance each must keep from the drill's surface.
//!
//! Names match case-insensitively with spaces, hyphens and underscores equivalent, so 3D
//! Slicer's "Facial nerve" is `facial_nerve`.

use serde::Serialize;

/// A named structure of the temporal bone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Structure {
    FacialNerve,
    ChordaTympani,
    Ossicles,
    ExternalAuditoryCanal,
    SigmoidSinus,
    Dura,
    Cochlea,
    RoundWindow,
}

impl Structure {
    pub const ALL: [Structure; 8] = [
        Structure::FacialNerve,
        Structure::ChordaTympani,
        Structure::Ossicles,
        Structure::ExternalAuditoryCanal,
        Structure::SigmoidSinus,
        Structure::Dura,
        Structure::Cochlea,
        Structure::RoundWindow,
    ];

    /// The structures the channel must keep clear of (the cochlea and its round window are
    /// where it ends).
    pub const CRITICAL: [Structure; 6] = [
        Structure::FacialNerve,
        Structure::ChordaTympani,
        Structure::Ossicles,
        Structure::ExternalAuditoryCanal,
        Structure::SigmoidSinus,
        Structure::Dura,
    ];

    /// The canonical name, snake case.
    pub fn name(self) -> &'static str {
        match self {
            Structure::FacialNerve => "facial_nerve",
            Structure::ChordaTympani => "chorda_tympani",
            Structure::Ossicles => "ossicles",
            Structure::ExternalAuditoryCanal => "external_auditory_canal",
            Structure::SigmoidSinus => "sigmoid_sinus",
            Structure::Dura => "dura",
            Structure::Cochlea => "cochlea",
            Structure::RoundWindow => "round_window",
        }
    }

    /// The structure a label's name means, if any: case-insensitive, with spaces, hyphens
    /// and underscores equivalent.
    pub fn parse(name: &str) -> Option<Self> {
        let key = normalise(name);
        Self::ALL.into_iter().find(|s| s.name() == key)
    }

    /// The least distance from the drill's surface the plan must keep, mm.
    ///
    /// - Facial nerve 0.4 mm, chorda tympani 0.3 mm: the clinical planning limits of the
    ///   Bern robot (Topsakal et al. 2022, Front Neurol 13:804507; Prinzen et al. 2023,
    ///   Laryngorhinootologie 102(S02):S197).
    /// - Ossicles 0.3 mm: assumption, the chorda's limit (a touch conducts drill noise to the
    ///   inner ear and may dislocate the incus).
    /// - External auditory canal, sigmoid sinus, dura 0.5 mm: assumption, a wall of bone left
    ///   intact over each (no planning limit was found for them).
    pub fn clinical_minimum_mm(self) -> f64 {
        match self {
            Structure::FacialNerve => 0.4,
            Structure::ChordaTympani | Structure::Ossicles => 0.3,
            Structure::ExternalAuditoryCanal | Structure::SigmoidSinus | Structure::Dura => 0.5,
            Structure::Cochlea | Structure::RoundWindow => 0.0,
        }
    }
}

impl std::fmt::Display for Structure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Lower case, with runs of spaces, hyphens and underscores made one underscore.
pub fn normalise(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    for c in name.trim().chars() {
        match c {
            ' ' | '-' | '_' | '\t' => {
                if !out.ends_with('_') {
                    out.push('_');
                }
            }
            c => out.extend(c.to_lowercase()),
        }
    }
    out.trim_matches('_').to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slicer_names_match_the_canonical_ones() {
        assert_eq!(
            Structure::parse("Facial nerve"),
            Some(Structure::FacialNerve)
        );
        assert_eq!(
            Structure::parse("CHORDA_TYMPANI"),
            Some(Structure::ChordaTympani)
        );
        assert_eq!(
            Structure::parse("  external  auditory-canal "),
            Some(Structure::ExternalAuditoryCanal)
        );
        assert_eq!(
            Structure::parse("round window"),
            Some(Structure::RoundWindow)
        );
        assert_eq!(Structure::parse("facial"), None);
        for s in Structure::ALL {
            assert_eq!(Structure::parse(s.name()), Some(s));
        }
    }

    #[test]
    fn the_nerve_keeps_more_than_the_chorda() {
        assert!(
            Structure::FacialNerve.clinical_minimum_mm()
                > Structure::ChordaTympani.clinical_minimum_mm()
        );
        assert!(
            Structure::CRITICAL
                .iter()
                .all(|s| s.clinical_minimum_mm() > 0.0)
        );
    }
}
