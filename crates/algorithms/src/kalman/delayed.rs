//! The paper's filter (sec. 5.3, eq. 10-12): a discrete Kalman filter whose state holds the
//! delayed positions that the late optical samples observe.
//!
//! Eq. 10's 12-state `x = [p(k-2), p(k-1), p(k), v(k)]` with eq. 12's
//! `A = [[0,1,0,0],[0,0,1,0],[0,0,1,T],[0,0,0,1]]` (3x3 blocks) and
//! `C = [[1,0,0,0],[0,0,0,1]]`. Where the paper is ambiguous, and what we chose:
//!
//! - eq. 11 is written as `x' = A x`, but eq. 12's A is a shift-and-integrate matrix: we run it
//!   as the discrete `x(k+1) = A x(k) + w`, `y = C x + n`.
//! - the filter is clocked at T = 20 ms; the tracker delivers at 25 Hz and the robot at its own
//!   rate. A step without an optical sample (or without a new encoder velocity) drops that row
//!   of C. Skipped steps are predicted through.
//! - R, Q are diagonal per axis (the paper gives no values, [`super::noise`]). With diagonal R
//!   and Q and a start covariance that is diagonal per axis, the 12x12 filter never couples the
//!   axes, so we run it as three 4-state filters: the same numbers (a test checks it against a
//!   literal 12x12 implementation) in a fraction of the time.
//! - Q acts on p(k) and v(k) only: p(k-1), p(k-2) are exact copies of earlier states.
//!
//! `D` is the number of states per axis: 4 is the paper's filter. The `timestamped-lag`
//! component uses `D = 6` (positions back to k-4, 80 ms) and observes the position at the
//! sample's measured lag, interpolated between the two grid states around it.

use nalgebra::{SMatrix, SVector, Vector3};

use super::space::Space;
use super::{ChannelNoise, EncoderPose, LagRule, OpticalPose};

/// Variance of the velocity state before any encoder velocity was seen ((unit/s)^2).
const INITIAL_VELOCITY_VAR: f64 = 1e2;

type Mat<const D: usize> = SMatrix<f64, D, D>;
type Vecd<const D: usize> = SVector<f64, D>;

/// The delayed-state filter of eq. 10-12 in space `S` with `D` states per axis.
#[derive(Debug, Clone)]
pub struct DelayedFilter<S: Space, const D: usize> {
    step_us: i64,
    noise: ChannelNoise,
    lag: LagRule,
    state: Option<State<S, D>>,
    last_encoder: Option<(i64, S::Value)>,
}

#[derive(Debug, Clone)]
struct State<S: Space, const D: usize> {
    /// Time of p(k), µs.
    t_us: i64,
    /// p(k-D+2) .. p(k), oldest first.
    hist: Vec<S::Value>,
    vel: Vector3<f64>,
    cov: [Mat<D>; 3],
}

/// The transition matrix of eq. 12 for one axis (D = 4), generalised to D - 1 positions.
pub fn transition<const D: usize>(t_s: f64) -> Mat<D> {
    let mut a = Mat::<D>::zeros();
    for i in 0..D - 2 {
        a[(i, i + 1)] = 1.0;
    }
    a[(D - 2, D - 2)] = 1.0;
    a[(D - 2, D - 1)] = t_s;
    a[(D - 1, D - 1)] = 1.0;
    a
}

impl<S: Space, const D: usize> DelayedFilter<S, D> {
    /// A filter stepped every `step_us` (the paper: 20 000 µs).
    pub fn new(step_us: i64, noise: ChannelNoise, lag: LagRule) -> Self {
        const { assert!(D >= 4, "at least p(k-2), p(k-1), p(k), v(k)") };
        Self {
            step_us: step_us.max(1),
            noise,
            lag,
            state: None,
            last_encoder: None,
        }
    }

    /// Forgets everything: the next optical sample starts the filter again.
    pub fn reset(&mut self) {
        self.state = None;
        self.last_encoder = None;
    }

    /// p(k) and v(k) of the last step, when started.
    pub fn estimate(&self) -> Option<(S::Value, Vector3<f64>)> {
        self.state.as_ref().map(|s| (s.hist[D - 2], s.vel))
    }

    /// The whole state, oldest position first, then the velocity (eq. 10's order).
    pub fn state(&self) -> Option<(&[S::Value], Vector3<f64>)> {
        self.state.as_ref().map(|s| (s.hist.as_slice(), s.vel))
    }

    /// One filter step at `now_us` with the optical sample that arrived since the last step
    /// (if any) and the encoder poses that arrived (oldest first, possibly none). Returns
    /// p(k) and v(k); `None` until the first optical sample.
    pub fn step(
        &mut self,
        now_us: i64,
        optical: Option<&OpticalPose>,
        encoders: &[EncoderPose],
    ) -> Option<(S::Value, Vector3<f64>)> {
        let v_meas = self.encoder_velocity(encoders);
        let Some(st) = self.state.as_mut() else {
            let z = S::from_pose(&optical?.pose);
            self.state = Some(self.start(now_us, z, v_meas));
            return self.estimate();
        };
        let t_s = self.step_us as f64 * 1e-6;
        while now_us - st.t_us >= self.step_us / 2 {
            predict(st, t_s, &self.noise);
            st.t_us += self.step_us;
        }
        let mut delta = [Vecd::<D>::zeros(); 3];
        if let Some(v) = v_meas {
            let mut h = Vecd::<D>::zeros();
            h[D - 1] = 1.0;
            let y = v - st.vel;
            for i in 0..3 {
                update(
                    &mut st.cov[i],
                    &mut delta[i],
                    &h,
                    y[i],
                    self.noise.velocity_var[i],
                );
            }
        }
        let row = optical.and_then(|o| Some((o, optical_row(st, self.lag, self.step_us, o)?)));
        if let Some((o, (h, pred))) = row {
            let y = S::diff(&S::from_pose(&o.pose), &pred);
            for i in 0..3 {
                update(
                    &mut st.cov[i],
                    &mut delta[i],
                    &h,
                    y[i],
                    self.noise.optical_var[i],
                );
            }
        }
        inject(st, &delta);
        self.estimate()
    }

    /// The velocity from the newest two encoder poses, when a new one arrived.
    fn encoder_velocity(&mut self, encoders: &[EncoderPose]) -> Option<Vector3<f64>> {
        let mut v = None;
        for e in encoders {
            let value = S::from_pose(&e.pose);
            if let Some((t0, v0)) = self.last_encoder {
                if e.at_us <= t0 {
                    continue;
                }
                v = Some(S::diff(&value, &v0) / ((e.at_us - t0) as f64 * 1e-6));
            }
            self.last_encoder = Some((e.at_us, value));
        }
        v
    }

    fn start(&self, now_us: i64, z: S::Value, v: Option<Vector3<f64>>) -> State<S, D> {
        let cov = std::array::from_fn(|i| {
            let mut d = Vecd::<D>::repeat(self.noise.optical_var[i]);
            d[D - 1] = v.map_or(INITIAL_VELOCITY_VAR, |_| self.noise.velocity_var[i]);
            Mat::<D>::from_diagonal(&d)
        });
        State {
            t_us: now_us,
            hist: vec![z; D - 1],
            vel: v.unwrap_or_else(Vector3::zeros),
            cov,
        }
    }
}

/// `x(k+1) = A x(k)`, `P = A P A^T + Q`.
fn predict<S: Space, const D: usize>(st: &mut State<S, D>, t_s: f64, noise: &ChannelNoise) {
    st.hist.rotate_left(1);
    st.hist[D - 2] = S::add(&st.hist[D - 3], &(st.vel * t_s));
    let a = transition::<D>(t_s);
    for i in 0..3 {
        let mut p = a * st.cov[i] * a.transpose();
        p[(D - 2, D - 2)] += noise.q_value[i];
        p[(D - 1, D - 1)] += noise.q_velocity[i];
        st.cov[i] = p;
    }
}

/// The row of C for an optical sample and the state's prediction of it, or `None` when its
/// lag is beyond the delayed states (too old to use).
fn optical_row<S: Space, const D: usize>(
    st: &State<S, D>,
    lag: LagRule,
    step_us: i64,
    o: &OpticalPose,
) -> Option<(Vecd<D>, S::Value)> {
    let steps = match lag {
        LagRule::TwoCycles => 2.0,
        LagRule::Timestamped => ((st.t_us - o.measured_at_us) as f64 / step_us as f64).max(0.0),
    };
    let j = steps.floor() as usize;
    let a = steps - j as f64;
    let newer = (D - 2).checked_sub(j)?;
    let mut h = Vecd::<D>::zeros();
    h[newer] = 1.0 - a;
    if a <= 1e-9 {
        return Some((h, st.hist[newer]));
    }
    let older = newer.checked_sub(1)?;
    h[older] = a;
    Some((h, S::interp(&st.hist[newer], &st.hist[older], a)))
}

/// One scalar row: innovation `y` of the accumulated error state `delta`, variance `r`.
fn update<const D: usize>(p: &mut Mat<D>, delta: &mut Vecd<D>, h: &Vecd<D>, y: f64, r: f64) {
    let ph = *p * h;
    let s = h.dot(&ph) + r;
    if s <= 0.0 || !s.is_finite() || !y.is_finite() {
        return;
    }
    let k = ph / s;
    *delta += k * (y - h.dot(delta));
    *p -= k * ph.transpose();
    *p = (*p + p.transpose()) * 0.5;
}

/// Moves the nominal state by the error state of this step.
fn inject<S: Space, const D: usize>(st: &mut State<S, D>, delta: &[Vecd<D>; 3]) {
    for (j, h) in st.hist.iter_mut().enumerate() {
        *h = S::add(h, &Vector3::new(delta[0][j], delta[1][j], delta[2][j]));
    }
    st.vel += Vector3::new(delta[0][D - 1], delta[1][D - 1], delta[2][D - 1]);
}
