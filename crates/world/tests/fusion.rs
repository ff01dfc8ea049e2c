//! Kalman fusion (sec. 5.3) against the simulated world: the TCP in `rob` from the tracker by
//! eq. 5 and from the encoders through the nominal kinematics, the filters stepped every 20 ms
//! with whatever arrived, scored against the world's truth. R comes from a static recording
//! made first, as the paper did. Each improved component is run alone, so that its gain shows.
//!
//! `cargo test -p otodrill-world --test fusion -- --nocapture` prints the table.

use nalgebra::{Isometry3, Vector3, Vector6};
use otodrill_algorithms::kalman::{
    ChannelNoise, Components, EncoderPose, FusionConfig, LowPass, OpticalPose, PoseFusion,
    estimate_static_noise, per_axis_variance,
};
use otodrill_devices::{MarkerId, TrackerFrame};
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Rob, Tcp};
use otodrill_world::clock::TimeUs;
use otodrill_world::world::World;

type Pose = Transform<Rob, Tcp>;

const STATIC_US: i64 = 3_000_000;
const RUN_US: i64 = 15_000_000;
/// Scores start one second after the motion starts (the filters have converged).
const SCORE_FROM_US: i64 = STATIC_US + 1_000_000;
const SPEED_MM_S: f64 = 5.0;

struct Rig {
    world: World,
    rob: MarkerId,
    drill: MarkerId,
}

impl Rig {
    fn new(system: &str, seed: u64) -> Self {
        let mut cfg = SystemConfig::from_embedded(system).unwrap().unwrap();
        // The tracker's drift is an error that wanders over seconds: no filter of the motion
        // removes it, and it would hide the lag these tests compare (it is measured elsewhere).
        cfg.sim.tracker.drift_rms_mm = 0.0;
        Self {
            world: World::from_system(&cfg, seed).unwrap(),
            rob: MarkerId("robot-base".into()),
            drill: MarkerId("drill".into()),
        }
    }

    /// Eq. 5 on a tracker frame: `(cam_T_rob)^-1 cam_T_tool tool_T_tcp`, if both are seen.
    fn optical(&self, f: &TrackerFrame) -> Option<OpticalPose> {
        let find = |id: &MarkerId| {
            let m = f.markers.iter().find(|m| &m.id == id)?;
            m.pose.value().map(|p| *p.isometry())
        };
        let iso = find(&self.rob)?.inverse() * find(&self.drill)? * self.world.scene().tool_t_tcp;
        Some(OpticalPose {
            measured_at_us: f.measured_at.0,
            received_at_us: f.received_at.0,
            pose: Pose::from_isometry(iso),
        })
    }

    /// The encoders' TCP in `rob` (nominal kinematics; `rob_T_base` as calibrated, here true).
    fn encoder(&self) -> EncoderPose {
        let iso = self.world.scene().rob_t_base * self.world.robot().measured_cp();
        EncoderPose {
            at_us: self.world.now().0,
            pose: Pose::from_isometry(iso),
        }
    }

    fn truth(&self) -> Isometry3<f64> {
        self.world.truth(&self.rob).unwrap().inverse() * self.world.true_tcp()
    }
}

/// Back and forth along base x at 5 mm/s (and a slow turn about base z), reversing every 2 s.
fn command(t_us: i64, cycle_s: f64) -> Vector6<f64> {
    if t_us < STATIC_US {
        return Vector6::zeros();
    }
    let dir = if ((t_us - STATIC_US) / 2_000_000) % 2 == 0 {
        1.0
    } else {
        -1.0
    };
    let s = dir * cycle_s;
    Vector6::new(SPEED_MM_S * s, 0.0, 0.0, 0.0, 0.0, 0.5f64.to_radians() * s)
}

#[derive(Default)]
struct Score {
    sq: f64,
    n: usize,
    max: f64,
    lag_num: f64,
    lag_den: f64,
    rot_sq: f64,
}

impl Score {
    fn add(&mut self, est: &Isometry3<f64>, truth: &Isometry3<f64>, vel: &Vector3<f64>) {
        let e = est.translation.vector - truth.translation.vector;
        self.sq += e.norm_squared();
        self.n += 1;
        self.max = self.max.max(e.norm());
        // Lag along the motion: -(e . v) / |v|^2 (seconds).
        self.lag_num -= e.dot(vel);
        self.lag_den += vel.norm_squared();
        self.rot_sq += est.rotation.angle_to(&truth.rotation).powi(2);
    }
    fn rms(&self) -> f64 {
        (self.sq / self.n.max(1) as f64).sqrt()
    }
    fn lag_ms(&self) -> f64 {
        self.lag_num / self.lag_den.max(1e-12) * 1e3
    }
    fn rot_rms_deg(&self) -> f64 {
        (self.rot_sq / self.n.max(1) as f64).sqrt().to_degrees()
    }
}

fn variants() -> Vec<Components> {
    let mut v = vec![Components::PAPER];
    v.extend(
        Components::NAMES
            .iter()
            .map(|n| Components::from_names([*n]).unwrap()),
    );
    v.push(Components::ALL);
    v
}

/// R from the static recording: the optical TCP's jitter and the encoder velocity's.
fn noise(optical: &[Pose], enc: &[EncoderPose]) -> (ChannelNoise, ChannelNoise) {
    let s = estimate_static_noise(optical).unwrap();
    let vel = |f: fn(&Pose) -> Vector3<f64>| {
        let v: Vec<_> = enc
            .windows(2)
            .map(|w| (f(&w[1].pose) - f(&w[0].pose)) / ((w[1].at_us - w[0].at_us) as f64 * 1e-6))
            .collect();
        per_axis_variance(&v).unwrap()
    };
    let vt = vel(|p| p.translation_mm());
    let vr = vel(|p| p.rotation().scaled_axis());
    // Accelerations: the controller reverses 5 mm/s within ~0.1 s; 0.5 deg/s likewise.
    let t = ChannelNoise::from_measured(s.position_var_mm2, vt, 50.0, 0.02);
    let r = ChannelNoise::from_measured(s.rotation_var_rad2, vr, 0.1, 0.02);
    (t, r)
}

/// Runs one system; `occlusion` hides the drill's marker over that window of measured time.
/// Returns the scores of raw optical, the 3 Hz low-pass, and each variant.
fn run(system: &str, seed: u64, occlusion: Option<(i64, i64)>) -> Vec<(String, Score)> {
    let mut rig = Rig::new(system, seed);
    if let Some((a, b)) = occlusion {
        let id = rig.drill.clone();
        rig.world.tracker_mut().occlude(&id, TimeUs(a), TimeUs(b));
    }
    let cycle_us = rig.world.robot().params().cycle_us;
    let (mut static_opt, mut static_enc) = (Vec::new(), Vec::new());
    let mut filters: Vec<PoseFusion> = Vec::new();
    let mut scores: Vec<(String, Score)> = ["raw optical (held)", "3 Hz low-pass"]
        .iter()
        .map(|s| (s.to_string(), Score::default()))
        .chain(variants().iter().map(|c| (c.label(), Score::default())))
        .collect();
    let (mut raw, mut lp, mut lp_out) = (None::<OpticalPose>, LowPass::new(3.0), None);
    let (mut next_robot, mut next_tick, mut encoders) = (cycle_us, 20_000, Vec::new());
    let mut prev_truth = rig.truth();
    while next_tick <= RUN_US {
        let t = next_robot.min(next_tick);
        rig.world.advance_to(TimeUs(t));
        if t == next_robot {
            encoders.push(rig.encoder());
            rig.world
                .robot_mut()
                .correct(&command(t, cycle_us as f64 * 1e-6));
            next_robot += cycle_us;
        }
        if t != next_tick {
            continue;
        }
        next_tick += 20_000;
        let optical = rig
            .world
            .tracker_mut()
            .poll(TimeUs(t))
            .and_then(|f| rig.optical(&f));
        if t <= STATIC_US {
            static_opt.extend(optical.map(|o| o.pose));
            static_enc.append(&mut encoders);
            if t == STATIC_US {
                let (tn, rn) = noise(&static_opt, &static_enc);
                let cfg = FusionConfig::paper(tn, rn);
                filters = variants()
                    .into_iter()
                    .map(|c| PoseFusion::new(cfg.with(c)))
                    .collect();
            }
            continue;
        }
        if let Some(o) = optical {
            raw = Some(o);
            lp_out = Some(lp.step(o.received_at_us, o.pose.translation_mm()));
        }
        let truth = rig.truth();
        let vel = (truth.translation.vector - prev_truth.translation.vector) / 0.02;
        prev_truth = truth;
        let ests: Vec<_> = filters
            .iter_mut()
            .map(|f| f.step(t, optical.as_ref(), &encoders))
            .collect();
        encoders.clear();
        if t < SCORE_FROM_US {
            continue;
        }
        if let (Some(r), Some(l)) = (raw, lp_out) {
            scores[0].1.add(r.pose.isometry(), &truth, &vel);
            let lp_pose = Isometry3::from_parts(l.into(), r.pose.rotation());
            scores[1].1.add(&lp_pose, &truth, &vel);
        }
        for (s, e) in scores[2..].iter_mut().zip(&ests) {
            let e = e.expect("every filter runs after its start");
            assert!(e.pose.translation_mm().iter().all(|v| v.is_finite()));
            s.1.add(e.pose.isometry(), &truth, &vel);
        }
    }
    scores
}

fn print(title: &str, scores: &[(String, Score)]) {
    println!(
        "\n{title}\n{:58} {:>9} {:>9} {:>8} {:>9}",
        "signal", "RMS mm", "max mm", "lag ms", "rot deg"
    );
    for (name, s) in scores {
        println!(
            "{name:58} {:9.4} {:9.4} {:8.1} {:9.4}",
            s.rms(),
            s.max,
            s.lag_ms(),
            s.rot_rms_deg()
        );
    }
}

fn get<'a>(scores: &'a [(String, Score)], name: &str) -> &'a Score {
    &scores.iter().find(|(n, _)| n == name).unwrap().1
}

#[test]
fn fusion_in_the_world_compensates_the_lag_and_each_component_helps() {
    for system in ["hannover", "vanderbilt"] {
        let scores = run(system, 7, None);
        print(
            &format!("{system}: back and forth at 5 mm/s, 20 ms filter"),
            &scores,
        );
        let raw = get(&scores, "raw optical (held)");
        let paper = get(&scores, "paper");
        let all = get(&scores, &Components::ALL.label());
        // Raw optical is about 40-60 ms late; the paper's filter removes most of it.
        assert!(raw.lag_ms() > 35.0, "{system}: raw lag {}", raw.lag_ms());
        assert!(
            raw.lag_ms() - paper.lag_ms() > 30.0,
            "{system}: paper lag {}",
            paper.lag_ms()
        );
        assert!(
            paper.rms() < 0.8 * raw.rms(),
            "{system}: {} vs {}",
            paper.rms(),
            raw.rms()
        );
        assert!(
            all.rms() <= paper.rms(),
            "{system}: {} vs {}",
            all.rms(),
            paper.rms()
        );
        assert!(
            all.lag_ms().abs() < 10.0,
            "{system}: improved lag {}",
            all.lag_ms()
        );
    }
}

#[test]
fn an_occlusion_of_the_drill_is_bridged_and_recovered() {
    // 0.6 s without the drill's marker while the robot moves, against the same run in view.
    let clear = run("vanderbilt", 7, None);
    let hidden = run("vanderbilt", 7, Some((7_000_000, 7_600_000)));
    print("vanderbilt, drill occluded 7.0-7.6 s", &hidden);
    for ((name, c), (_, h)) in clear[2..].iter().zip(&hidden[2..]) {
        assert!(
            h.rms() < 1.25 * c.rms(),
            "{name}: RMS {} vs {} in view",
            h.rms(),
            c.rms()
        );
        assert!(
            h.max < 1.5 * c.max,
            "{name}: max {} vs {} in view",
            h.max,
            c.max
        );
    }
}
