//! Translation and orientation fused together, the variant chosen by [`Components`].
//!
//! | components | translation | orientation |
//! |---|---|---|
//! | none ([`Components::PAPER`]) | [`DelayedFilter`]`<Position, 4>`, lag = 2 cycles | the same on Euler Z-Y-X |
//! | `timestamped-lag` | [`DelayedFilter`]`<_, 6>`, lag from `measured_at` | same |
//! | `encoder-propagation` | [`OffsetFilter`] | same |
//! | `quaternion-orientation` | (unchanged) | the orientation filter on [`Quat`] instead of Euler |

use nalgebra::Vector3;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Rob, Tcp};

use super::delayed::DelayedFilter;
use super::offset::OffsetFilter;
use super::space::{EulerZyx, Position, Quat, Space};
use super::{ChannelNoise, EncoderPose, LagRule, OpticalPose, PAPER_STEP_US};

/// Which improvements over the paper's filter are on (all off: the paper's filter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Components {
    /// `timestamped-lag`: optical samples at their `measured_at`, not two cycles back.
    pub timestamped_lag: bool,
    /// `encoder-propagation`: encoder poses at the robot's rate carry the state.
    pub encoder_propagation: bool,
    /// `quaternion-orientation`: multiplicative quaternion filter instead of Euler angles.
    pub quaternion_orientation: bool,
}

impl Components {
    pub const PAPER: Self = Self {
        timestamped_lag: false,
        encoder_propagation: false,
        quaternion_orientation: false,
    };
    pub const ALL: Self = Self {
        timestamped_lag: true,
        encoder_propagation: true,
        quaternion_orientation: true,
    };
    /// The names of the components, as configuration and reports spell them.
    pub const NAMES: [&'static str; 3] = [
        "timestamped-lag",
        "encoder-propagation",
        "quaternion-orientation",
    ];

    /// The components named in `names` (unknown names are returned as the error).
    pub fn from_names<'a>(names: impl IntoIterator<Item = &'a str>) -> Result<Self, &'a str> {
        let mut c = Self::PAPER;
        for n in names {
            match n {
                "timestamped-lag" => c.timestamped_lag = true,
                "encoder-propagation" => c.encoder_propagation = true,
                "quaternion-orientation" => c.quaternion_orientation = true,
                other => return Err(other),
            }
        }
        Ok(c)
    }

    /// `"paper"`, or the names of the components that are on, joined by `+`.
    pub fn label(&self) -> String {
        let on = [
            self.timestamped_lag,
            self.encoder_propagation,
            self.quaternion_orientation,
        ];
        let names: Vec<_> = Self::NAMES
            .iter()
            .zip(on)
            .filter_map(|(n, on)| on.then_some(*n))
            .collect();
        if names.is_empty() {
            "paper".into()
        } else {
            names.join("+")
        }
    }
}

/// Everything a [`PoseFusion`] needs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FusionConfig {
    /// The filter's sample time (the paper: 20 000 µs).
    pub step_us: i64,
    pub translation: ChannelNoise,
    pub rotation: ChannelNoise,
    pub components: Components,
    /// How much encoder history `encoder-propagation` keeps, µs (longer than the tracker's lag).
    pub horizon_us: i64,
}

impl FusionConfig {
    /// The paper's filter with the given noise.
    pub fn paper(translation: ChannelNoise, rotation: ChannelNoise) -> Self {
        Self {
            step_us: PAPER_STEP_US,
            translation,
            rotation,
            components: Components::PAPER,
            horizon_us: 200_000,
        }
    }

    pub fn with(mut self, components: Components) -> Self {
        self.components = components;
        self
    }
}

/// The fused TCP at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseEstimate {
    pub at_us: i64,
    pub pose: Transform<Rob, Tcp>,
    pub velocity_mm_s: Vector3<f64>,
    /// Rad/s: Euler rates on the paper's filter, the angular velocity in `rob` otherwise.
    pub angular_velocity: Vector3<f64>,
    /// Age at `at_us` of the newest optical sample used (the caller's staleness check).
    pub optical_age_us: i64,
}

#[derive(Debug, Clone)]
enum Track<S: Space> {
    Paper(Box<DelayedFilter<S, 4>>),
    Delayed(Box<DelayedFilter<S, 6>>),
    Offset(Box<OffsetFilter<S>>),
}

impl<S: Space> Track<S> {
    fn new(c: &FusionConfig, noise: ChannelNoise) -> Self {
        let lag = if c.components.timestamped_lag {
            LagRule::Timestamped
        } else {
            LagRule::TwoCycles
        };
        match (c.components.encoder_propagation, lag) {
            (true, _) => Self::Offset(Box::new(OffsetFilter::new(
                c.step_us,
                noise,
                lag,
                c.horizon_us,
            ))),
            (false, LagRule::TwoCycles) => {
                Self::Paper(Box::new(DelayedFilter::new(c.step_us, noise, lag)))
            }
            (false, LagRule::Timestamped) => {
                Self::Delayed(Box::new(DelayedFilter::new(c.step_us, noise, lag)))
            }
        }
    }

    fn reset(&mut self) {
        match self {
            Self::Paper(f) => f.reset(),
            Self::Delayed(f) => f.reset(),
            Self::Offset(f) => f.reset(),
        }
    }

    fn step(
        &mut self,
        now_us: i64,
        o: Option<&OpticalPose>,
        e: &[EncoderPose],
    ) -> Option<(S::Value, Vector3<f64>)> {
        match self {
            Self::Paper(f) => f.step(now_us, o, e),
            Self::Delayed(f) => f.step(now_us, o, e),
            Self::Offset(f) => f.step(now_us, o, e),
        }
    }
}

#[derive(Debug, Clone)]
enum Orientation {
    Euler(Track<EulerZyx>),
    Quat(Track<Quat>),
}

/// The paper's fusion (sec. 5.3) or an improved variant: translation and orientation each in
/// their own filter, which differ only in their state (as the paper).
#[derive(Debug, Clone)]
pub struct PoseFusion {
    config: FusionConfig,
    translation: Track<Position>,
    orientation: Orientation,
    last_optical_us: Option<i64>,
}

impl PoseFusion {
    pub fn new(config: FusionConfig) -> Self {
        let orientation = if config.components.quaternion_orientation {
            Orientation::Quat(Track::new(&config, config.rotation))
        } else {
            Orientation::Euler(Track::new(&config, config.rotation))
        };
        Self {
            translation: Track::new(&config, config.translation),
            orientation,
            config,
            last_optical_us: None,
        }
    }

    pub fn config(&self) -> &FusionConfig {
        &self.config
    }

    pub fn reset(&mut self) {
        self.translation.reset();
        match &mut self.orientation {
            Orientation::Euler(t) => t.reset(),
            Orientation::Quat(t) => t.reset(),
        }
        self.last_optical_us = None;
    }

    /// One filter step at `now_us` (call it every `step_us`) with the optical sample that
    /// arrived since the last step, if any, and the encoder poses that arrived, oldest first.
    /// `None` until both filters have started (the first optical sample; with
    /// `encoder-propagation` also an encoder pose before it).
    pub fn step(
        &mut self,
        now_us: i64,
        optical: Option<&OpticalPose>,
        encoders: &[EncoderPose],
    ) -> Option<PoseEstimate> {
        if let Some(o) = optical {
            self.last_optical_us = Some(o.measured_at_us);
        }
        let p = self.translation.step(now_us, optical, encoders);
        let r = match &mut self.orientation {
            Orientation::Euler(t) => t
                .step(now_us, optical, encoders)
                .map(|(v, w)| (EulerZyx::to_rotation(&v), w)),
            Orientation::Quat(t) => t.step(now_us, optical, encoders),
        };
        let ((p, v), (q, w)) = (p?, r?);
        Some(PoseEstimate {
            at_us: now_us,
            pose: Transform::from_parts(p, q),
            velocity_mm_s: v,
            angular_velocity: w,
            optical_age_us: now_us - self.last_optical_us?,
        })
    }
}
