//! Faults injected into a simulated session, each where it would arise: occlusions and a
//! patient's jump in the world, a silent or damaged device on the wire (its simulator sends
//! nothing, or bytes the workstation's driver must refuse). A [`Schedule`] is handed to the loop
//! as its observer and switches each fault on at its time.

use nalgebra::Isometry3;
use otodrill_devices::{MarkerId, TimeUs};
use otodrill_runtime::link::Observer;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

use crate::link::{FaultSwitch, WireFaults};

/// A fault and when it starts; `duration_s` where it ends by itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Injection {
    pub fault: Fault,
    pub at_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    OccludeTool(Option<f64>),
    OccludeBase(Option<f64>),
    OccludePatient(Option<f64>),
    RobotSilent,
    TrackerSilent,
    PatientJump(f64),
    RobotGarbage,
    NanPose,
}

/// The latest a fault may start, and the longest it may last, s: a simulated drilling lasts
/// minutes, and a day keeps every time far inside the microsecond clock's range.
pub const MAX_FAULT_S: f64 = 86_400.0;

impl Injection {
    /// `FAULT@SECONDS`, e.g. `occlude-tool:0.5@12`, `patient-jump:2@10`, `robot-silent@8`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (f, at) = s
            .rsplit_once('@')
            .ok_or_else(|| format!("{s:?}: expected FAULT@SECONDS"))?;
        let at_s: f64 = at
            .parse()
            .map_err(|_| format!("{s:?}: {at:?} is not a time in seconds"))?;
        let (name, arg) = f.split_once(':').map_or((f, None), |(n, a)| (n, Some(a)));
        let num = |a: Option<&str>| {
            a.map(|v| match v.parse::<f64>() {
                Ok(x) if x.is_finite() && (0.0..=MAX_FAULT_S).contains(&x.abs()) => Ok(x),
                Ok(_) => Err(format!(
                    "{s:?}: {v:?} must be a number of at most {MAX_FAULT_S}"
                )),
                Err(_) => Err(format!("{s:?}: {v:?} is not a number")),
            })
            .transpose()
        };
        let fault = match name {
            "occlude-tool" => Fault::OccludeTool(num(arg)?),
            "occlude-base" => Fault::OccludeBase(num(arg)?),
            "occlude-patient" => Fault::OccludePatient(num(arg)?),
            "robot-silent" => Fault::RobotSilent,
            "tracker-silent" => Fault::TrackerSilent,
            "patient-jump" => {
                Fault::PatientJump(num(arg)?.ok_or_else(|| format!("{s:?}: patient-jump:MM"))?)
            }
            "robot-garbage" => Fault::RobotGarbage,
            "nan-pose" => Fault::NanPose,
            _ => {
                return Err(format!(
                    "{s:?}: unknown fault; one of occlude-tool, occlude-base, occlude-patient, robot-silent, tracker-silent, patient-jump:MM, robot-garbage, nan-pose"
                ));
            }
        };
        if !(at_s.is_finite() && (0.0..=MAX_FAULT_S).contains(&at_s)) {
            return Err(format!(
                "{s:?}: the time must be from 0 to {MAX_FAULT_S} s after the drilling's start"
            ));
        }
        let negative = matches!(
            fault,
            Fault::OccludeTool(Some(d)) | Fault::OccludeBase(Some(d)) | Fault::OccludePatient(Some(d))
                if d < 0.0
        );
        if negative {
            return Err(format!("{s:?}: a duration must be >= 0"));
        }
        Ok(Self { fault, at_s })
    }
}

/// Faults at their times on a simulated link's world and wire, from `start` (the loop's
/// cycle zero).
pub struct Schedule {
    world: SharedWorld,
    switch: FaultSwitch,
    faults: Vec<(TimeUs, Fault, bool)>,
}

impl Schedule {
    pub fn new(
        world: SharedWorld,
        switch: FaultSwitch,
        start: TimeUs,
        faults: &[Injection],
    ) -> Self {
        let at = |s: f64| TimeUs(start.0.saturating_add((s * 1e6) as i64));
        Self {
            world,
            switch,
            faults: faults
                .iter()
                .map(|f| (at(f.at_s), f.fault.clone(), false))
                .collect(),
        }
    }

    /// The earliest fault's time.
    pub fn first(&self) -> Option<TimeUs> {
        self.faults.iter().map(|f| f.0).min()
    }
}

impl Observer for Schedule {
    fn before_cycle(&mut self, t: TimeUs) {
        let mut wire = WireFaults::default();
        let mut w = self.world.lock();
        for (at, fault, applied) in &mut self.faults {
            inject(&mut w, t, *at, fault, applied, &mut wire);
        }
        self.switch.set(wire);
    }
}

/// Applies one fault at cycle time `t` (it starts at `at`): to the world, or as a wire fault.
fn inject(
    w: &mut World,
    t: TimeUs,
    at: TimeUs,
    fault: &Fault,
    applied: &mut bool,
    wire: &mut WireFaults,
) {
    if t < at {
        return;
    }
    let until = |d: &Option<f64>| d.map_or(TimeUs(i64::MAX), |d| TimeUs(at.0 + (d * 1e6) as i64));
    let occlude = |w: &mut World, name: &str, d: &Option<f64>| {
        w.tracker_mut()
            .occlude(&MarkerId(name.into()), at, until(d))
    };
    let first = !*applied;
    *applied = true;
    match fault {
        Fault::OccludeTool(d) if first => occlude(w, "drill", d),
        Fault::OccludeBase(d) if first => occlude(w, "robot-base", d),
        Fault::OccludePatient(d) if first => occlude(w, "patient", d),
        Fault::PatientJump(mm) if first => {
            w.patient_mut()
                .push(t, Isometry3::translation(*mm, 0.0, 0.0), 50_000)
        }
        Fault::RobotSilent => wire.robot_silent = true,
        Fault::TrackerSilent => wire.tracker_silent = true,
        Fault::RobotGarbage => wire.robot_garbage = true,
        Fault::NanPose => wire.nan_pose = true,
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_and_durations_outside_their_range_are_refused_naming_the_injection() {
        for bad in [
            "robot-silent@9.3e12",
            "robot-silent@-1",
            "robot-silent@inf",
            "occlude-tool:-0.5@3",
            "occlude-tool:1e300@3",
            "patient-jump:nan@3",
        ] {
            let e = Injection::parse(bad).expect_err(bad);
            assert!(e.contains(bad), "{e}");
        }
        let ok = Injection::parse("occlude-tool:0.5@86400").unwrap();
        assert_eq!(ok.at_s, MAX_FAULT_S);
        assert!(
            Injection::parse("patient-jump:-2@10").is_ok(),
            "a jump may go either way"
        );
    }
}
