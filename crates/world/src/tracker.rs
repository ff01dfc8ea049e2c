//! A simulated optical tracker (sec. 3.2): frames at a fixed rate, each delivered a latency
//! after the instant it describes; every marker's position carries noise and the body's pose is
//! then fitted to its marker geometry, as a real tracker does, so rotation noise and its lever
//! arm on a drill tip come out of the geometry. Bodies leave the measurement volume, are
//! occluded in episodes, and whole frames are sometimes dropped.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Point3, Vector3};
use otodrill_algorithms::registration::register;
use otodrill_devices::{MarkerId, Sample, Status, TrackedMarker, TrackerFrame};
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Cam, Marker};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp};

use crate::clock::{Periodic, TimeUs};
use crate::marker_error::{MarkerErrorParams, MarkerErrors};
use crate::streams::{Source, Streams, gauss3};

/// Where the tracker can measure, in camera coordinates (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MeasurementVolume {
    /// Everywhere (a room-calibrated multi-camera system, as DTrack reports it).
    Unbounded,
    /// A pyramid along +z: `near_mm <= z <= far_mm`, |x| <= z tan(half_x), |y| <= z tan(half_y).
    Pyramid {
        near_mm: f64,
        far_mm: f64,
        half_angle_x_deg: f64,
        half_angle_y_deg: f64,
    },
}

impl MeasurementVolume {
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        match *self {
            Self::Unbounded => true,
            Self::Pyramid {
                near_mm,
                far_mm,
                half_angle_x_deg,
                half_angle_y_deg,
            } => {
                (near_mm..=far_mm).contains(&p.z)
                    && p.x.abs() <= p.z * half_angle_x_deg.to_radians().tan()
                    && p.y.abs() <= p.z * half_angle_y_deg.to_radians().tan()
            }
        }
    }
}

/// The parameters of a simulated tracker.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerParams {
    /// Frame period (25 Hz: 40 000 µs).
    pub period_us: i64,
    /// Age of a frame when it is delivered, µs (the paper: about 40 ms).
    pub latency_us: i64,
    /// Uniform jitter added to the latency, ± µs.
    pub latency_jitter_us: i64,
    /// How each marker's position errs ([`crate::marker_error`]): white jitter, correlated
    /// drift and a bias over the volume that add in power to the accuracy figure.
    pub error: MarkerErrorParams,
    pub volume: MeasurementVolume,
    /// Probability that a whole frame is lost.
    pub drop_probability: f64,
    /// Occlusion episodes per body and second, and their mean duration.
    pub occlusion_rate_per_s: f64,
    pub occlusion_mean_s: f64,
}

/// A tracked rigid body: its id and its markers in its own frame (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    pub id: MarkerId,
    pub markers_mm: Vec<Point3<f64>>,
}

/// The simulated tracker.
#[derive(Debug, Clone)]
pub struct SimTracker {
    params: TrackerParams,
    bodies: Vec<Body>,
    clock: Periodic,
    in_flight: VecDeque<TrackerFrame>,
    occluded_until: Vec<TimeUs>,
    injected: Vec<(usize, TimeUs, TimeUs)>,
    /// Pairs of bodies whose ids are swapped in the frames captured in a window.
    swapped: Vec<(usize, usize, TimeUs, TimeUs)>,
    noise: ChaCha8Rng,
    errors: MarkerErrors,
    drift: ChaCha8Rng,
    occlusion: ChaCha8Rng,
    drops: ChaCha8Rng,
    jitter: ChaCha8Rng,
}

impl SimTracker {
    pub fn new(params: TrackerParams, bodies: Vec<Body>, streams: &Streams) -> Self {
        let n = bodies.len();
        let mut drift = streams.stream(Source::TrackerDrift);
        let errors = MarkerErrors::new(
            params.error,
            params.period_us as f64 * 1e-6,
            &mut streams.stream(Source::TrackerBias),
            &mut drift,
        );
        Self {
            errors,
            drift,
            clock: Periodic::new(params.period_us, 0),
            params,
            bodies,
            in_flight: VecDeque::new(),
            occluded_until: vec![TimeUs(i64::MIN); n],
            injected: Vec::new(),
            swapped: Vec::new(),
            noise: streams.stream(Source::TrackerNoise),
            occlusion: streams.stream(Source::TrackerOcclusion),
            drops: streams.stream(Source::TrackerDrops),
            jitter: streams.stream(Source::TrackerJitter),
        }
    }

    pub fn params(&self) -> &TrackerParams {
        &self.params
    }

    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// When the next frame is captured.
    pub fn next_capture(&self) -> TimeUs {
        self.clock.next()
    }

    /// Hides body `id` from the cameras from `from` until `until` (fault injection).
    pub fn occlude(&mut self, id: &MarkerId, from: TimeUs, until: TimeUs) {
        if let Some(i) = self.bodies.iter().position(|b| &b.id == id) {
            self.injected.push((i, from, until));
        }
    }

    /// Reports body `a`'s pose under `b`'s id and `b`'s under `a`'s in the frames captured from
    /// `from` until `until` (fault injection: bodies mixed up in the tracker's configuration).
    pub fn swap_ids(&mut self, a: &MarkerId, b: &MarkerId, from: TimeUs, until: TimeUs) {
        let find = |id: &MarkerId| self.bodies.iter().position(|x| &x.id == id);
        if let (Some(i), Some(j)) = (find(a), find(b)) {
            self.swapped.push((i, j, from, until));
        }
    }

    /// Captures every frame due by `now`; `truth(id)` is the true `cam_T_body` (None: not in
    /// the scene).
    pub fn capture(&mut self, now: TimeUs, truth: &dyn Fn(&MarkerId) -> Option<Isometry3<f64>>) {
        while self.clock.next() <= now {
            let at = self.clock.next();
            self.clock.fire(at);
            let frame = self.frame(at, self.clock.count(), truth);
            if !self
                .drops
                .random_bool(self.params.drop_probability.clamp(0.0, 1.0))
            {
                self.in_flight.push_back(frame);
            }
        }
    }

    /// The newest frame delivered by `now` (older undelivered ones are skipped, as a driver
    /// that polls once per cycle would see them).
    pub fn poll(&mut self, now: TimeUs) -> Option<TrackerFrame> {
        let mut newest = None;
        while self.in_flight.front().is_some_and(|f| f.received_at <= now) {
            newest = self.in_flight.pop_front();
        }
        newest
    }

    fn frame(
        &mut self,
        at: TimeUs,
        number: u64,
        truth: &dyn Fn(&MarkerId) -> Option<Isometry3<f64>>,
    ) -> TrackerFrame {
        let j = self.params.latency_jitter_us;
        let jitter = if j > 0 {
            self.jitter.random_range(-j..=j)
        } else {
            0
        };
        let received_at = TimeUs(at.0 + self.params.latency_us + jitter);
        self.errors.step(&mut self.drift);
        let mut markers = (0..self.bodies.len())
            .map(|i| {
                let (pose, quality) = self.measure(i, at, truth);
                let pose = match pose {
                    Ok(p) => Sample::valid(p, at, received_at),
                    Err(status) => Sample::unusable(status, at, received_at),
                };
                TrackedMarker {
                    id: self.bodies[i].id.clone(),
                    pose,
                    quality,
                }
            })
            .collect::<Vec<_>>();
        for (i, j, from, until) in &self.swapped {
            if (*from..*until).contains(&at) {
                let (a, b) = (markers[*i].id.clone(), markers[*j].id.clone());
                markers[*i].id = b;
                markers[*j].id = a;
            }
        }
        TrackerFrame {
            frame_number: number,
            measured_at: at,
            received_at,
            markers,
        }
    }

    fn occluded(&mut self, i: usize, at: TimeUs) -> bool {
        if self
            .injected
            .iter()
            .any(|(b, from, until)| *b == i && (*from..*until).contains(&at))
        {
            return true;
        }
        // A new episode starts in this frame with probability rate x period.
        let p = (self.params.occlusion_rate_per_s * self.params.period_us as f64 * 1e-6)
            .clamp(0.0, 1.0);
        if at >= self.occluded_until[i] && self.occlusion.random_bool(p) {
            let mean = self.params.occlusion_mean_s.max(1e-6);
            let len_s = Exp::new(1.0 / mean).map_or(mean, |e| e.sample(&mut self.occlusion));
            self.occluded_until[i] = TimeUs(at.0 + (len_s * 1e6) as i64);
        }
        at < self.occluded_until[i]
    }

    /// One body's measured pose (or why there is none) and its fit RMS (mm).
    fn measure(
        &mut self,
        i: usize,
        at: TimeUs,
        truth: &dyn Fn(&MarkerId) -> Option<Isometry3<f64>>,
    ) -> (Result<Transform<Cam, Marker>, Status>, Option<f64>) {
        let occluded = self.occluded(i, at);
        // Every marker's jitter is drawn every frame, seen or not, so that one body's visibility
        // (an occlusion, the volume, a tool put away) never shifts the noise of the others.
        let sigma = self.errors.jitter_sigma_mm();
        let rng = &mut self.noise;
        let jitter: Vec<Vector3<f64>> = self.bodies[i]
            .markers_mm
            .iter()
            .map(|_| gauss3(rng, sigma))
            .collect();
        let Some(cam_t_body) = truth(&self.bodies[i].id) else {
            return (Err(Status::Missing), None);
        };
        if occluded {
            return (Err(Status::Missing), None);
        }
        let body = &self.bodies[i];
        let seen: Vec<Point3<f64>> = body.markers_mm.iter().map(|m| cam_t_body * m).collect();
        if !seen.iter().all(|p| self.params.volume.contains(p)) {
            return (Err(Status::OutOfVolume), None);
        }
        let errors = &self.errors;
        let noisy: Vec<Point3<f64>> = seen
            .iter()
            .zip(jitter)
            .map(|(p, j)| p + errors.error(p, j))
            .collect();
        match register::<Cam, Marker>(&noisy, &body.markers_mm, None) {
            Ok(fit) => (Ok(fit.fixed_t_moving), Some(fit.fre_rms_mm)),
            Err(_) => (Err(Status::Missing), None),
        }
    }
}

#[cfg(test)]
mod tests;
