//! The control law of sec. 5.1: separate PI controllers on the TCP's position and orientation,
//! giving the differential motion command of one cycle.
//!
//! - Position error: p_des - p_act.
//! - Orientation error: q_err = q_des · q_act⁻¹ (the quaternion product of the paper), its
//!   hemisphere fixed (q0 >= 0), then q0 set to 1 and the result normalised, as the paper
//!   does; the vector part of that, times 2, is the rotation-vector error (exact for small
//!   errors, bounded and monotonic for large ones).
//! - Anti-windup: the integral is clamped and does not grow while the output saturates.
//! - Step limits: the translation and the rotation of one cycle are scaled down to the limits.
//!
//! Both poses are given in the same frame (`rob`, eq. 5 and 6); [`to_base`] turns the command
//! into the robot's BASE frame with the calibrated `rob_T_base`.

use nalgebra::{Isometry3, Quaternion, UnitQuaternion, Vector3, Vector6};
use otodrill_geometry::quaternion::hemisphere;

/// Gains of the two PI controllers (per cycle output = kp e + ki ∫ e dt).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PiGains {
    pub kp_position: f64,
    pub ki_position_per_s: f64,
    pub kp_orientation: f64,
    pub ki_orientation_per_s: f64,
}

/// Limits of one cycle's command and of the integrators.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PiLimits {
    pub max_step_mm: f64,
    pub max_step_rad: f64,
    /// Largest integral contribution, mm and rad.
    pub max_integral_mm: f64,
    pub max_integral_rad: f64,
}

/// The PI controller pair.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseController {
    gains: PiGains,
    limits: PiLimits,
    integral_mm_s: Vector3<f64>,
    integral_rad_s: Vector3<f64>,
}

/// The orientation error of sec. 5.1 as a rotation vector (rad).
pub fn orientation_error(q_des: &UnitQuaternion<f64>, q_act: &UnitQuaternion<f64>) -> Vector3<f64> {
    let v = hemisphere(&(q_des * q_act.inverse())).imag();
    let q1 = Quaternion::new(1.0, v.x, v.y, v.z).normalize();
    q1.imag() * 2.0
}

/// Scales `v` down to norm `max` if it is longer.
fn clamp_norm(v: Vector3<f64>, max: f64) -> (Vector3<f64>, bool) {
    let n = v.norm();
    if n > max && n > 0.0 {
        (v * (max / n), true)
    } else {
        (v, false)
    }
}

impl PoseController {
    pub fn new(gains: PiGains, limits: PiLimits) -> Self {
        Self {
            gains,
            limits,
            integral_mm_s: Vector3::zeros(),
            integral_rad_s: Vector3::zeros(),
        }
    }

    /// Clears the integrators (after a stop, before a new approach).
    pub fn reset(&mut self) {
        self.integral_mm_s = Vector3::zeros();
        self.integral_rad_s = Vector3::zeros();
    }

    /// One cycle: the increment [translation mm; rotation vector rad] that moves `actual`
    /// toward `desired`, both in the same frame; `dt_s` is the cycle time.
    pub fn step(
        &mut self,
        desired: &Isometry3<f64>,
        actual: &Isometry3<f64>,
        dt_s: f64,
    ) -> Vector6<f64> {
        self.step_with(desired, actual, &Vector6::zeros(), dt_s)
    }

    /// [`Self::step`] plus a feed-forward increment `[mm; rad]` (the desired pose's own motion
    /// this cycle), inside the same step limits: a moving target is followed without the
    /// lag a PI needs to build up on a ramp.
    pub fn step_with(
        &mut self,
        desired: &Isometry3<f64>,
        actual: &Isometry3<f64>,
        feed_forward: &Vector6<f64>,
        dt_s: f64,
    ) -> Vector6<f64> {
        let (g, l) = (self.gains, self.limits);
        let e_p = desired.translation.vector - actual.translation.vector;
        let e_r = orientation_error(&desired.rotation, &actual.rotation);
        let (ff_p, ff_r) = (
            feed_forward.fixed_rows::<3>(0).into_owned(),
            feed_forward.fixed_rows::<3>(3).into_owned(),
        );
        let (u_p, sat_p) = clamp_norm(
            e_p * g.kp_position + self.integral_mm_s * g.ki_position_per_s + ff_p,
            l.max_step_mm,
        );
        let (u_r, sat_r) = clamp_norm(
            e_r * g.kp_orientation + self.integral_rad_s * g.ki_orientation_per_s + ff_r,
            l.max_step_rad,
        );
        // Conditional integration: only while the output is not saturated (anti-windup).
        if !sat_p && g.ki_position_per_s > 0.0 {
            let max = l.max_integral_mm / g.ki_position_per_s;
            self.integral_mm_s = clamp_norm(self.integral_mm_s + e_p * dt_s, max).0;
        }
        if !sat_r && g.ki_orientation_per_s > 0.0 {
            let max = l.max_integral_rad / g.ki_orientation_per_s;
            self.integral_rad_s = clamp_norm(self.integral_rad_s + e_r * dt_s, max).0;
        }
        Vector6::new(u_p.x, u_p.y, u_p.z, u_r.x, u_r.y, u_r.z)
    }
}

/// How many equal cycles a move of `translation_mm` and `rotation_rad` (rotation vector) needs
/// so that no cycle's step exceeds `max_step_mm` or `max_step_rad` (at least one).
pub fn steps_within(
    translation_mm: &Vector3<f64>,
    rotation_rad: &Vector3<f64>,
    max_step_mm: f64,
    max_step_rad: f64,
) -> u32 {
    (translation_mm.norm() / max_step_mm)
        .max(rotation_rad.norm() / max_step_rad)
        .ceil()
        .max(1.0) as u32
}

/// An increment computed in `rob` expressed in the robot's BASE frame: both the translation and
/// the rotation vector are rotated by `base_R_rob` (the rotation of `(rob_T_base)⁻¹`); the
/// rotation stays about the TCP, as the robot's TOOL.
pub fn to_base(increment_in_rob: &Vector6<f64>, rob_t_base: &Isometry3<f64>) -> Vector6<f64> {
    let r = rob_t_base.rotation.inverse();
    let t = r * increment_in_rob.fixed_rows::<3>(0).into_owned();
    let w = r * increment_in_rob.fixed_rows::<3>(3).into_owned();
    Vector6::new(t.x, t.y, t.z, w.x, w.y, w.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Translation3;

    fn ctl(kp: f64, ki: f64) -> PoseController {
        let gains = PiGains {
            kp_position: kp,
            ki_position_per_s: ki,
            kp_orientation: kp,
            ki_orientation_per_s: ki,
        };
        let limits = PiLimits {
            max_step_mm: 0.1,
            max_step_rad: 0.002,
            max_integral_mm: 0.05,
            max_integral_rad: 0.001,
        };
        PoseController::new(gains, limits)
    }

    #[test]
    fn proportional_step_and_limits() {
        let mut c = ctl(0.5, 0.0);
        let des = Isometry3::translation(0.1, 0.0, 0.0);
        let u = c.step(&des, &Isometry3::identity(), 0.012);
        assert_relative_eq!(u[0], 0.05, epsilon = 1e-12);
        let far = Isometry3::translation(10.0, 10.0, 0.0);
        let u = c.step(&far, &Isometry3::identity(), 0.012);
        assert_relative_eq!(u.fixed_rows::<3>(0).norm(), 0.1, epsilon = 1e-12);
        assert_relative_eq!(u[0], u[1], epsilon = 1e-12);
    }

    #[test]
    fn orientation_error_is_the_rotation_vector_for_small_angles_and_turns_the_short_way() {
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.001));
        assert_relative_eq!(
            orientation_error(&q, &UnitQuaternion::identity()),
            Vector3::new(0.0, 0.0, 0.001),
            epsilon = 1e-9
        );
        let e181 = orientation_error(
            &UnitQuaternion::from_scaled_axis(Vector3::z() * 181f64.to_radians()),
            &UnitQuaternion::identity(),
        );
        assert!(e181.z < 0.0, "181 degrees is corrected as -179: {e181}");
    }

    #[test]
    fn a_closed_loop_converges_with_little_overshoot_and_integral_removes_a_bias() {
        // A plant that executes 90 % of each command (a gain error): P alone leaves nothing to
        // remove here, but a constant disturbance is removed only by the integral.
        for (ki, want_residual) in [(0.0, true), (2.0, false)] {
            let mut c = ctl(0.4, ki);
            let des =
                Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.0), UnitQuaternion::identity());
            let mut x = 0.0;
            for _ in 0..2000 {
                let act = Isometry3::translation(x, 0.0, 0.0);
                let u = c.step(&des, &act, 0.012);
                x += 0.9 * u[0] - 0.002; // a drift of -2 µm per cycle
                assert!(x < 0.5 + 0.025, "overshoot under 5 % of the step: {x}");
            }
            let residual = 0.5 - x;
            assert_eq!(
                residual > 0.004,
                want_residual,
                "ki {ki}: residual {residual}"
            );
        }
    }

    #[test]
    fn windup_is_limited_while_saturated() {
        let mut c = ctl(0.5, 5.0);
        let far = Isometry3::translation(100.0, 0.0, 0.0);
        for _ in 0..1000 {
            c.step(&far, &Isometry3::identity(), 0.012);
        }
        // Arriving at the target the integral has not wound up: the command drops at once.
        let u = c.step(&Isometry3::identity(), &Isometry3::identity(), 0.012);
        assert!(u.norm() < 1e-12, "{u}");
    }

    #[test]
    fn commands_are_rotated_into_base() {
        let rob_t_base = Isometry3::from_parts(
            Translation3::new(5.0, 0.0, 0.0),
            UnitQuaternion::from_scaled_axis(Vector3::z() * std::f64::consts::FRAC_PI_2),
        );
        let u = to_base(&Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.1), &rob_t_base);
        // base_R_rob turns rob x into base -y; the translation of rob_T_base does not matter.
        assert_relative_eq!(
            u,
            Vector6::new(0.0, -1.0, 0.0, 0.0, 0.0, 0.1),
            epsilon = 1e-12
        );
    }

    /// A ramp (the insertion at constant speed) followed by a robot that moves by what it is
    /// told: proportional control alone lags by v / kp (closed form), with the feed-forward
    /// the lag decays to nothing.
    #[test]
    fn feed_forward_removes_the_lag_on_a_ramp() {
        let (v, kp) = (0.01, 0.3); // mm per cycle, per cycle
        let settled_lag = |ff: bool| {
            let mut c = ctl(kp, 0.0);
            let mut x = 0.0;
            let mut lag = 0.0;
            for k in 0..200 {
                let d = v * f64::from(k);
                let des = Isometry3::translation(d, 0.0, 0.0);
                let act = Isometry3::translation(x, 0.0, 0.0);
                let feed = Vector6::new(if ff && k > 0 { v } else { 0.0 }, 0.0, 0.0, 0.0, 0.0, 0.0);
                lag = d - x;
                x += c.step_with(&des, &act, &feed, 0.012)[0];
            }
            lag
        };
        assert!(settled_lag(true).abs() < 1e-9, "{}", settled_lag(true));
        assert_relative_eq!(settled_lag(false), v / kp, max_relative = 1e-6);
    }
}
