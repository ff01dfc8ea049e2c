//! Post-drill evaluation (paper sec. 6.4): the pre- and post-drill CTs are registered by their
//! spheres, each planned trajectory is carried into the post-drill scan, the drilled channel
//! is measured there ([`crate::channel`]), and the errors are reported in the pre-drill
//! (planning) image space:
//! - **target error**: distance from the end of the drilled channel to the planned target;
//! - **axis error**: perpendicular distance from the planned target to the drilled axis.
//!
//! Spheres found in the two scans may come in different orders (and one scan may show a
//! sphere the other misses): they are paired by their inter-sphere distances
//! ([`match_spheres`]) before the point-based registration of `otodrill_algorithms`.

use nalgebra::Point3;
use otodrill_algorithms::registration::register;
use otodrill_formats::Trajectory;
use otodrill_geometry::{Img, Transform};

use crate::channel::{Channel, ChannelSearch, find_channel};
use crate::error::ImagingError;
use crate::localise::{LocaliseParams, find_fiducials};
use crate::volume::Volume;

/// The result for one trajectory, pre-drill image space (LPS mm).
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryResult {
    pub name: String,
    pub target_error_mm: f64,
    pub axis_error_mm: f64,
    /// The channel, mapped into the pre-drill space.
    pub channel: Channel,
}

/// The whole evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    pub trajectories: Vec<TrajectoryResult>,
    /// Maps post-drill image coordinates to pre-drill ones.
    pub pre_t_post: Transform<Img, Img>,
    pub sphere_fre_rms_mm: f64,
    /// (pre index, post index) of the paired spheres, in the order found.
    pub pairs: Vec<(usize, usize)>,
}

/// Pairs `pre` with `post` points so that all pairwise distances agree within `tol_mm`,
/// pairing as many as possible (at least 3), then the smallest squared disagreement. An
/// arrangement whose distances cannot tell two pairings apart (e.g. an isosceles triangle)
/// is an error rather than a guess. Exhaustive with pruning; at most 12 points per side.
pub fn match_spheres(
    pre: &[Point3<f64>],
    post: &[Point3<f64>],
    tol_mm: f64,
) -> Result<Vec<(usize, usize)>, ImagingError> {
    if pre.len() > 12 || post.len() > 12 {
        return Err(ImagingError::Fiducials(format!(
            "{} and {} spheres: at most 12 per scan can be paired",
            pre.len(),
            post.len()
        )));
    }
    let mut search = Search {
        pre,
        post,
        tol: tol_mm,
        best: Vec::new(),
        current: Vec::new(),
    };
    search.extend(0, 0.0);
    let mut best = std::mem::take(&mut search.best);
    best.sort_by(|a, b| b.0.len().cmp(&a.0.len()).then(a.1.total_cmp(&b.1)));
    let Some((pairs, _)) = best.first().cloned() else {
        return Err(ImagingError::Fiducials("no spheres to pair".into()));
    };
    if pairs.len() < 3 {
        return Err(ImagingError::Fiducials(format!(
            "only {} spheres of the pre-drill ({}) and post-drill ({}) scans agree in their \
             distances within {tol_mm} mm; 3 are needed",
            pairs.len(),
            pre.len(),
            post.len()
        )));
    }
    let rivals = best
        .iter()
        .filter(|(p, _)| p.len() == pairs.len() && *p != pairs)
        .count();
    if rivals > 0 {
        return Err(ImagingError::Fiducials(format!(
            "the {} spheres' distances fit {} pairings (a symmetric arrangement): cannot tell \
             which sphere is which",
            pairs.len(),
            rivals + 1
        )));
    }
    Ok(pairs)
}

struct Search<'a> {
    pre: &'a [Point3<f64>],
    post: &'a [Point3<f64>],
    tol: f64,
    /// Maximal pairings found and their cost.
    best: Vec<(Vec<(usize, usize)>, f64)>,
    current: Vec<(usize, usize)>,
}

impl Search<'_> {
    fn extend(&mut self, i: usize, cost: f64) {
        if i == self.pre.len() {
            if self.current.len() >= 3 {
                self.best.push((self.current.clone(), cost));
            }
            return;
        }
        for j in 0..self.post.len() {
            if self.current.iter().any(|&(_, q)| q == j) {
                continue;
            }
            let mut add = 0.0;
            let fits = self.current.iter().all(|&(p, q)| {
                let e = (self.pre[i] - self.pre[p]).norm() - (self.post[j] - self.post[q]).norm();
                add += e * e;
                e.abs() <= self.tol
            });
            if fits {
                self.current.push((i, j));
                self.extend(i + 1, cost + add);
                self.current.pop();
            }
        }
        // Leave pre sphere i unpaired (not seen in the other scan), if 3 can still pair.
        if self.current.len() + (self.pre.len() - i - 1) >= 3 {
            self.extend(i + 1, cost);
        }
    }
}

/// Evaluates every planned trajectory (`plan` in pre-drill image space).
pub fn evaluate(
    pre: &Volume,
    post: &Volume,
    plan: &[Trajectory],
    sphere_diameter_mm: f64,
    search: &ChannelSearch,
) -> Result<Evaluation, ImagingError> {
    evaluate_with(
        pre,
        post,
        plan,
        &LocaliseParams::new(sphere_diameter_mm),
        search,
    )
}

/// [`evaluate`] with the spheres looked for as `params` says (a threshold for a material
/// whose value comes near theirs).
pub fn evaluate_with(
    pre: &Volume,
    post: &Volume,
    plan: &[Trajectory],
    params: &LocaliseParams,
    search: &ChannelSearch,
) -> Result<Evaluation, ImagingError> {
    let params = params.clone();
    let pre_s: Vec<Point3<f64>> = find_fiducials(pre, &params)?
        .iter()
        .map(|f| f.position_lps_mm)
        .collect();
    let post_s: Vec<Point3<f64>> = find_fiducials(post, &params)?
        .iter()
        .map(|f| f.position_lps_mm)
        .collect();
    let pairs = match_spheres(&pre_s, &post_s, 1.0)?;
    let fixed: Vec<_> = pairs.iter().map(|&(p, _)| pre_s[p]).collect();
    let moving: Vec<_> = pairs.iter().map(|&(_, q)| post_s[q]).collect();
    let reg = register::<Img, Img>(&fixed, &moving, None)?;
    let pre_t_post = reg.fixed_t_moving;
    let post_t_pre = pre_t_post.inverse();
    let trajectories = plan
        .iter()
        .map(|t| {
            let entry = post_t_pre.transform_point(&t.entry_lps_mm);
            let target = post_t_pre.transform_point(&t.target_lps_mm);
            let ch = find_channel(post, &entry, &target, search, &t.label)?;
            let channel = Channel {
                point_lps_mm: pre_t_post.transform_point(&ch.point_lps_mm),
                direction: pre_t_post.transform_vector(&ch.direction),
                end_lps_mm: pre_t_post.transform_point(&ch.end_lps_mm),
                ..ch
            };
            Ok(errors_of(&t.label, &t.target_lps_mm, channel))
        })
        .collect::<Result<_, ImagingError>>()?;
    Ok(Evaluation {
        trajectories,
        pre_t_post,
        sphere_fre_rms_mm: reg.fre_rms_mm,
        pairs,
    })
}

/// Target and axis errors of a channel (same space as `target`).
pub fn errors_of(name: &str, target: &Point3<f64>, channel: Channel) -> TrajectoryResult {
    let r = target - channel.point_lps_mm;
    let axis = (r - channel.direction * r.dot(&channel.direction)).norm();
    TrajectoryResult {
        name: name.to_string(),
        target_error_mm: (channel.end_lps_mm - target).norm(),
        axis_error_mm: axis,
        channel,
    }
}

/// Mean and sample standard deviation (0 for fewer than 2 values).
pub fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    if values.is_empty() {
        return (0.0, 0.0);
    }
    let mean = values.iter().sum::<f64>() / n;
    let sd = if values.len() > 1 {
        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (mean, sd)
}
