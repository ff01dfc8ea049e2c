//! The procedure as a state machine: idle → registered → calibrated → aligned
//! → drilling → retracting → done, with a latched fault and the operator's resume. Every
//! transition is logged with its reason. Drilling is impossible until registration and
//! calibration have passed their quality gates.

use otodrill_devices::TimeUs;

/// The procedure's states (the names are those `sim run` reports).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum State {
    Idle,
    Registered,
    Calibrated,
    Aligned,
    Drilling,
    Retracting,
    Done,
    Fault,
}

impl State {
    pub fn name(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Registered => "registered",
            Self::Calibrated => "calibrated",
            Self::Aligned => "aligned",
            Self::Drilling => "drilling",
            Self::Retracting => "retracting",
            Self::Done => "done",
            Self::Fault => "fault",
        }
    }
}

/// Quality gates that registration and calibration must pass.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QualityGates {
    pub max_fre_mm: f64,
    pub max_predicted_tre_mm: f64,
    pub max_calibration_rms_mm: f64,
    pub max_hand_eye_residual_mm: f64,
}

impl QualityGates {
    /// The workstation's gates: registration FRE and predicted TRE, and the drill's
    /// calibration residual, within 1 mm (the paper's sub-millimetre goal); the hand-eye loop
    /// residual within 2 mm (the loop closes on the tracker, so the base calibration matters
    /// less).
    pub const DEFAULT: Self = Self {
        max_fre_mm: 1.0,
        max_predicted_tre_mm: 1.0,
        max_calibration_rms_mm: 1.0,
        max_hand_eye_residual_mm: 2.0,
    };
}

/// What happens to the procedure.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A registration with its FRE and the largest predicted TRE over the plan's targets.
    Registration { fre_mm: f64, predicted_tre_mm: f64 },
    /// A tool calibration with its RMS residual and the hand-eye loop residual.
    Calibration {
        rms_mm: f64,
        hand_eye_residual_mm: f64,
    },
    /// The TCP holds at the standoff on the planned line.
    Aligned,
    /// The operator starts drilling (the spindle is at its set speed).
    StartDrilling,
    /// The drill reached the target, or the operator asked to come back.
    Retract,
    /// The drill is back at the standoff.
    Retracted,
    /// The safety supervisor stopped the robot.
    Fault(String),
    /// The operator resumes after a fault.
    Resume,
}

/// A logged transition.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Transition {
    pub at: TimeUs,
    pub from: State,
    pub to: State,
    pub reason: String,
}

/// Why an event was refused (the state does not change).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refused {
    #[error("{what} {value:.3} mm is not a measured value (finite, not negative)")]
    NotMeasured { what: &'static str, value: f64 },
    #[error("{what} {value:.3} mm exceeds its gate of {gate:.3} mm")]
    Gate {
        what: &'static str,
        value: f64,
        gate: f64,
    },
    #[error("`{event}` is not allowed in state {state}")]
    NotNow { event: String, state: &'static str },
}

/// The procedure.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Procedure {
    state: State,
    gates: QualityGates,
    registered: bool,
    calibrated: bool,
    before_fault: State,
    log: Vec<Transition>,
}

/// A residual passes its gate when it was measured (finite, not negative) and is within it.
fn gate(what: &'static str, value: f64, gate: f64) -> Result<(), Refused> {
    if !(value.is_finite() && value >= 0.0) {
        return Err(Refused::NotMeasured { what, value });
    }
    match value <= gate {
        true => Ok(()),
        false => Err(Refused::Gate { what, value, gate }),
    }
}

impl Procedure {
    pub fn new(gates: QualityGates) -> Self {
        Self {
            state: State::Idle,
            gates,
            registered: false,
            calibrated: false,
            before_fault: State::Idle,
            log: Vec::new(),
        }
    }

    pub fn state(&self) -> State {
        self.state
    }

    pub fn log(&self) -> &[Transition] {
        &self.log
    }

    /// The spindle runs while drilling and while retracting (sec. 6.1), never in a fault.
    pub fn spindle_on(&self) -> bool {
        matches!(self.state, State::Drilling | State::Retracting)
    }

    fn go(&mut self, at: TimeUs, to: State, reason: impl Into<String>) -> State {
        let t = Transition {
            at,
            from: self.state,
            to,
            reason: reason.into(),
        };
        self.state = to;
        self.log.push(t);
        to
    }

    /// Registered and calibrated in either order: both must pass before aligning.
    fn prepared(&self) -> State {
        match (self.registered, self.calibrated) {
            (true, true) => State::Calibrated,
            (true, false) => State::Registered,
            _ => State::Idle,
        }
    }

    /// Handles one event at `at`; the new state, or why the event was refused.
    pub fn handle(&mut self, at: TimeUs, event: Event) -> Result<State, Refused> {
        let g = self.gates;
        let s = self.state;
        let not_now = |e: &Event| Refused::NotNow {
            event: format!("{e:?}"),
            state: s.name(),
        };
        match (&event, s) {
            (Event::Fault(why), st) if st != State::Fault => {
                self.before_fault = st;
                Ok(self.go(at, State::Fault, why.clone()))
            }
            (Event::Resume, State::Fault) => {
                let back = self.before_fault;
                Ok(self.go(at, back, "operator resumed"))
            }
            (
                Event::Registration {
                    fre_mm,
                    predicted_tre_mm,
                },
                State::Idle | State::Registered | State::Calibrated,
            ) => {
                gate("FRE", *fre_mm, g.max_fre_mm)?;
                gate("predicted TRE", *predicted_tre_mm, g.max_predicted_tre_mm)?;
                self.registered = true;
                let to = self.prepared();
                Ok(self.go(
                    at,
                    to,
                    format!(
                        "registration passed: FRE {fre_mm:.3} mm, TRE {predicted_tre_mm:.3} mm"
                    ),
                ))
            }
            (
                Event::Calibration {
                    rms_mm,
                    hand_eye_residual_mm,
                },
                State::Idle | State::Registered | State::Calibrated,
            ) => {
                gate("calibration RMS", *rms_mm, g.max_calibration_rms_mm)?;
                gate(
                    "hand-eye residual",
                    *hand_eye_residual_mm,
                    g.max_hand_eye_residual_mm,
                )?;
                self.calibrated = true;
                let to = self.prepared();
                Ok(self.go(at, to, format!("calibration passed: RMS {rms_mm:.3} mm")))
            }
            (Event::Aligned, State::Calibrated) => {
                Ok(self.go(at, State::Aligned, "at the standoff on the line"))
            }
            (Event::StartDrilling, State::Aligned) => {
                Ok(self.go(at, State::Drilling, "operator started drilling"))
            }
            (Event::Retract, State::Drilling) => {
                Ok(self.go(at, State::Retracting, "target reached or operator retracts"))
            }
            (Event::Retracted, State::Retracting) => {
                Ok(self.go(at, State::Done, "back at the standoff"))
            }
            _ => Err(not_now(&event)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gates() -> QualityGates {
        QualityGates {
            max_fre_mm: 0.5,
            max_predicted_tre_mm: 0.6,
            max_calibration_rms_mm: 0.3,
            max_hand_eye_residual_mm: 1.0,
        }
    }

    fn t(ms: i64) -> TimeUs {
        TimeUs::from_millis(ms)
    }

    #[test]
    fn the_whole_procedure_in_order() {
        let mut p = Procedure::new(gates());
        assert_eq!(
            p.handle(
                t(1),
                Event::Registration {
                    fre_mm: 0.2,
                    predicted_tre_mm: 0.3
                }
            ),
            Ok(State::Registered)
        );
        assert_eq!(
            p.handle(
                t(2),
                Event::Calibration {
                    rms_mm: 0.1,
                    hand_eye_residual_mm: 0.4
                }
            ),
            Ok(State::Calibrated)
        );
        assert_eq!(p.handle(t(3), Event::Aligned), Ok(State::Aligned));
        assert!(!p.spindle_on());
        assert_eq!(p.handle(t(4), Event::StartDrilling), Ok(State::Drilling));
        assert!(p.spindle_on());
        assert_eq!(p.handle(t(5), Event::Retract), Ok(State::Retracting));
        assert!(
            p.spindle_on(),
            "the drill keeps spinning while it comes back"
        );
        assert_eq!(p.handle(t(6), Event::Retracted), Ok(State::Done));
        assert_eq!(p.log().len(), 6);
        assert!(p.log()[0].reason.contains("FRE 0.200"));
    }

    #[test]
    fn drilling_is_impossible_before_the_gates_pass() {
        let mut p = Procedure::new(gates());
        assert!(matches!(
            p.handle(t(1), Event::StartDrilling),
            Err(Refused::NotNow { .. })
        ));
        let bad = p.handle(
            t(2),
            Event::Registration {
                fre_mm: 0.9,
                predicted_tre_mm: 0.3,
            },
        );
        assert!(matches!(bad, Err(Refused::Gate { what: "FRE", .. })));
        assert_eq!(p.state(), State::Idle);
        assert!(
            p.handle(
                t(3),
                Event::Registration {
                    fre_mm: 0.2,
                    predicted_tre_mm: f64::NAN
                }
            )
            .is_err()
        );
        p.handle(
            t(4),
            Event::Calibration {
                rms_mm: 0.1,
                hand_eye_residual_mm: 0.2,
            },
        )
        .unwrap();
        assert_eq!(p.state(), State::Idle, "calibrated but not registered");
        assert!(p.handle(t(5), Event::Aligned).is_err());
        p.handle(
            t(6),
            Event::Registration {
                fre_mm: 0.2,
                predicted_tre_mm: 0.3,
            },
        )
        .unwrap();
        assert_eq!(p.state(), State::Calibrated, "either order");
    }

    #[test]
    fn a_fault_latches_and_stops_the_spindle_until_resume() {
        let mut p = Procedure::new(gates());
        p.handle(
            t(1),
            Event::Registration {
                fre_mm: 0.2,
                predicted_tre_mm: 0.3,
            },
        )
        .unwrap();
        p.handle(
            t(2),
            Event::Calibration {
                rms_mm: 0.1,
                hand_eye_residual_mm: 0.4,
            },
        )
        .unwrap();
        p.handle(t(3), Event::Aligned).unwrap();
        p.handle(t(4), Event::StartDrilling).unwrap();
        assert_eq!(
            p.handle(t(5), Event::Fault("occlusion-tool".into())),
            Ok(State::Fault)
        );
        assert!(!p.spindle_on());
        assert!(
            p.handle(t(6), Event::Retract).is_err(),
            "nothing but resume while faulted"
        );
        assert!(p.handle(t(6), Event::Fault("again".into())).is_err());
        assert_eq!(p.handle(t(7), Event::Resume), Ok(State::Drilling));
        assert_eq!(p.log().last().unwrap().reason, "operator resumed");
    }
}
