//! The quality gates before the robot may align (the procedure's): the registration's FRE and
//! predicted TRE, the drill's calibration residual and the hand-eye loop residual, each the
//! value that step measured or its file recorded.

use otodrill_devices::TimeUs;
use otodrill_formats::setup::{DrillFile, HandEyeFile, RegistrationFile};
use otodrill_runtime::procedure::{Event, Procedure, QualityGates, Refused};

/// The registration's event for the procedure.
pub fn registration_event(r: &RegistrationFile) -> Event {
    Event::Registration {
        fre_mm: r.fre_rms_mm,
        predicted_tre_mm: r.worst_predicted_tre_mm(),
    }
}

/// Checks the registration's gate alone (before the robot moves for the other steps).
pub fn check_registration(r: &RegistrationFile) -> Result<(), Refused> {
    Procedure::new(QualityGates::DEFAULT)
        .handle(TimeUs(0), registration_event(r))
        .map(drop)
}

/// Checks the drill's calibration's gate alone.
pub fn check_drill(d: &DrillFile) -> Result<(), Refused> {
    Procedure::new(QualityGates::DEFAULT)
        .handle(
            TimeUs(0),
            Event::Calibration {
                rms_mm: d.gated_residual_mm(),
                hand_eye_residual_mm: 0.0,
            },
        )
        .map(drop)
}

/// Checks the hand-eye calibration's gate alone (the drill's residual taken as passing).
pub fn check_hand_eye(h: &HandEyeFile) -> Result<(), Refused> {
    Procedure::new(QualityGates::DEFAULT)
        .handle(
            TimeUs(0),
            Event::Calibration {
                rms_mm: 0.0,
                hand_eye_residual_mm: h.translation_residual_mm,
            },
        )
        .map(drop)
}

/// A procedure past both gates at `at`, or the gate that refused.
pub fn passed(
    at: TimeUs,
    r: &RegistrationFile,
    d: &DrillFile,
    h: &HandEyeFile,
) -> Result<Procedure, Refused> {
    let mut p = Procedure::new(QualityGates::DEFAULT);
    p.handle(at, registration_event(r))?;
    p.handle(
        at,
        Event::Calibration {
            rms_mm: d.gated_residual_mm(),
            hand_eye_residual_mm: h.translation_residual_mm,
        },
    )?;
    Ok(p)
}
