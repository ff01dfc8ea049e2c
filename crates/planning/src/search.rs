//! The search: every straight line from the target out through the skull (or through the
//! entry region), scored by the smallest excess of a structure's clearance over what it
//! requires, on a grid of directions and then refined around the best few.
//!
//! Along a line from the target `T` in direction `u`, at distance `t` from the target, a
//! structure `s` at surface distance `d_s(t)` from the axis requires
//! `r_drill + R(t) + c_s`: the drill's radius, the predicted 99.9 % radius of the error across
//! the channel there, and the clinical minimum. The line's score is
//! `min over s and t of d_s(t) − (r_drill + R(t) + c_s)`; the plan maximises it.

use nalgebra::{Point3, Unit, Vector3};
use otodrill_imaging::Volume;

use crate::distance::DistanceField;
use crate::error::PlanError;
use crate::margin::{ErrorModel, Profile};
use crate::structures::Structure;
use crate::surface::skull_exit;

/// Where the entry may lie: a label of the label map (the line's skull exit must touch it).
#[derive(Debug, Clone, Copy)]
pub struct EntryRegion<'a> {
    pub labels: &'a Volume,
    pub value: u32,
}

impl EntryRegion<'_> {
    /// Whether a voxel of the region lies within one voxel of `p`.
    fn contains(&self, p: &Point3<f64>) -> bool {
        let q = self.labels.lps_to_index(p);
        let near = |c: f64| [c.floor(), c.ceil()];
        near(q.x).iter().any(|i| {
            near(q.y).iter().any(|j| {
                near(q.z).iter().any(|k| {
                    (*i >= 0.0 && *j >= 0.0 && *k >= 0.0)
                        && self
                            .labels
                            .get(*i as usize, *j as usize, *k as usize)
                            .is_some_and(|v| crate::labels::label_of(v) == self.value)
                })
            })
        })
    }

    /// The cone from `target` that holds the region: its axis and half-angle (rad).
    fn cone(&self, target: &Point3<f64>) -> Option<(Unit<Vector3<f64>>, f64)> {
        let [nx, ny, nz] = self.labels.dims();
        let mut dirs = Vec::new();
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let l = self.labels.linear_index(i, j, k);
                    if crate::labels::label_of(self.labels.voxels()[l]) == self.value {
                        let p = self
                            .labels
                            .index_to_lps(&Point3::new(i as f64, j as f64, k as f64));
                        dirs.extend(Unit::try_new(p - target, 1e-9));
                    }
                }
            }
        }
        let axis = Unit::try_new(dirs.iter().map(|d| d.into_inner()).sum(), 1e-9)?;
        let half = dirs.iter().map(|d| d.angle(&axis)).fold(0.0, f64::max);
        Some((axis, half))
    }
}

/// How the search runs.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchOptions {
    pub drill_diameter_mm: f64,
    /// The CT value of the skull's surface, HU.
    pub bone_threshold_hu: f32,
    /// The longest channel, mm.
    pub max_depth_mm: f64,
    /// The grid of directions, degrees between neighbours.
    pub grid_step_deg: f64,
    /// The refinement stops at this step, degrees.
    pub refine_to_deg: f64,
    /// Distinct plans reported beside the best.
    pub runners_up: usize,
    /// Plans closer than this are one, degrees.
    pub separation_deg: f64,
    /// Samples along a line, mm apart.
    pub sample_mm: f64,
}

impl Default for SearchOptions {
    fn default() -> Self {
        Self {
            drill_diameter_mm: 1.8,
            bone_threshold_hu: crate::surface::BONE_THRESHOLD_HU,
            max_depth_mm: 80.0,
            grid_step_deg: 2.0,
            refine_to_deg: 0.01,
            runners_up: 3,
            separation_deg: 5.0,
            sample_mm: 0.1,
        }
    }
}

/// What the search looks in.
pub struct Scene<'a> {
    pub ct: &'a Volume,
    pub fields: &'a [DistanceField],
    pub target: Point3<f64>,
    pub entry_region: Option<EntryRegion<'a>>,
    pub error: &'a dyn ErrorModel,
    pub options: SearchOptions,
}

/// One structure's nearest approach to a line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    pub structure: Structure,
    /// Least surface distance from the drill's surface, mm (capped with the field).
    pub clearance_mm: f64,
    /// The least excess over the required clearance, and where (distance from the target).
    pub excess_mm: f64,
    pub at_mm: f64,
    /// What it required there from the drill's surface: R(t) + c_s, mm.
    pub required_mm: f64,
}

/// A scored line.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// From the target toward the entry.
    pub outward: Unit<Vector3<f64>>,
    pub entry: Point3<f64>,
    pub depth_mm: f64,
    pub approaches: Vec<Approach>,
    pub profile: Profile,
}

impl Line {
    /// The smallest excess over all structures (the score), with its structure.
    pub fn limiting(&self) -> Option<&Approach> {
        self.approaches
            .iter()
            .min_by(|a, b| a.excess_mm.total_cmp(&b.excess_mm))
    }

    pub fn score(&self) -> f64 {
        self.limiting().map_or(f64::INFINITY, |a| a.excess_mm)
    }
}

impl<'a> Scene<'a> {
    /// The same scene about another target.
    pub fn clone_for(&self, target: Point3<f64>) -> Scene<'a> {
        Scene {
            ct: self.ct,
            fields: self.fields,
            target,
            entry_region: self.entry_region,
            error: self.error,
            options: self.options.clone(),
        }
    }

    /// The line from the target in direction `outward`: `None` when it does not leave the skull
    /// within reach or misses the entry region.
    pub fn line(&self, outward: Unit<Vector3<f64>>) -> Result<Option<Line>, PlanError> {
        let o = &self.options;
        let Some(depth) = skull_exit(
            self.ct,
            &self.target,
            &outward,
            o.max_depth_mm,
            o.bone_threshold_hu,
        ) else {
            return Ok(None);
        };
        let entry = self.target + outward.as_ref() * depth;
        if self.entry_region.is_some_and(|r| !r.contains(&entry)) {
            return Ok(None);
        }
        let profile = Profile::along(self.error, &self.target, &entry)?;
        let radius = 0.5 * o.drill_diameter_mm;
        let n = (depth / o.sample_mm).ceil().max(1.0) as usize;
        let mut approaches: Vec<Approach> = self
            .fields
            .iter()
            .map(|f| Approach {
                structure: f.structure,
                clearance_mm: f64::INFINITY,
                excess_mm: f64::INFINITY,
                at_mm: 0.0,
                required_mm: 0.0,
            })
            .collect();
        for k in 0..=n {
            let t = depth * k as f64 / n as f64;
            let p = self.target + outward.as_ref() * t;
            let r = profile.at(t).radius_999_mm;
            for (a, f) in approaches.iter_mut().zip(self.fields) {
                let clearance = f.surface_distance_mm(&p) - radius;
                let required = r + a.structure.clinical_minimum_mm();
                a.clearance_mm = a.clearance_mm.min(clearance);
                if clearance - required < a.excess_mm {
                    a.excess_mm = clearance - required;
                    a.at_mm = t;
                    a.required_mm = required;
                }
            }
        }
        Ok(Some(Line {
            outward,
            entry,
            depth_mm: depth,
            approaches,
            profile,
        }))
    }

    /// The directions of the grid: evenly over the sphere (a Fibonacci lattice), those in the
    /// entry region's cone when there is one.
    fn grid(&self) -> Vec<Unit<Vector3<f64>>> {
        let step = self.options.grid_step_deg.to_radians();
        let n = ((4.0 * std::f64::consts::PI) / (step * step)).ceil() as usize;
        let cone = self.entry_region.and_then(|r| r.cone(&self.target));
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|k| {
                let z = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * k as f64;
                Unit::new_normalize(Vector3::new(r * a.cos(), r * a.sin(), z))
            })
            .filter(|d| cone.is_none_or(|(axis, half)| d.angle(&axis) <= half + step))
            .collect()
    }

    /// Refines `start` by a pattern search on the sphere: steps in four directions of its
    /// tangent plane, halved when none improves.
    fn refine(&self, start: Line) -> Result<Line, PlanError> {
        let mut best = start;
        let mut step = self.options.grid_step_deg.to_radians();
        let stop = self.options.refine_to_deg.to_radians();
        while step >= stop {
            let u = best.outward.into_inner();
            let e1 = u
                .cross(&Vector3::z())
                .try_normalize(1e-6)
                .unwrap_or_else(|| u.cross(&Vector3::x()).normalize());
            let e2 = u.cross(&e1);
            let mut moved = false;
            for (a, b) in [
                (1.0, 0.0),
                (-1.0, 0.0),
                (0.0, 1.0),
                (0.0, -1.0),
                (0.7, 0.7),
                (-0.7, -0.7),
                (0.7, -0.7),
                (-0.7, 0.7),
            ] {
                let d = Unit::new_normalize(u + (e1 * a + e2 * b) * step.tan());
                if let Some(l) = self.line(d)?
                    && l.score() > best.score()
                {
                    best = l;
                    moved = true;
                    break;
                }
            }
            if !moved {
                step *= 0.5;
            }
        }
        Ok(best)
    }

    /// The best line and the best distinct others (at least `separation_deg` from it and from
    /// each other), best first, and how many directions the grid held. `progress(done, total)`
    /// counts the grid's directions.
    pub fn search(&self, progress: &dyn Fn(usize, usize)) -> Result<(Vec<Line>, usize), PlanError> {
        let grid = self.grid();
        let mut scored = Vec::new();
        for (k, d) in grid.iter().enumerate() {
            if let Some(l) = self.line(*d)? {
                scored.push(l);
            }
            if k % 256 == 0 {
                progress(k, grid.len());
            }
        }
        progress(grid.len(), grid.len());
        if scored.is_empty() {
            let searched = match self.entry_region {
                Some(_) => "the entry region",
                None => "the skull's surface",
            };
            return Err(PlanError::NoPath {
                searched: searched.into(),
                why: format!(
                    "none of {} directions leaves the bone (CT >= {} HU) within {} mm{}",
                    grid.len(),
                    self.options.bone_threshold_hu,
                    self.options.max_depth_mm,
                    match self.entry_region {
                        Some(_) => " through the region",
                        None => "",
                    }
                ),
            });
        }
        scored.sort_by(|a, b| b.score().total_cmp(&a.score()));
        let separation = self.options.separation_deg.to_radians();
        let wanted = 2 * (self.options.runners_up + 1);
        let mut seeds: Vec<Line> = Vec::new();
        for l in scored {
            if seeds.len() == wanted {
                break;
            }
            if seeds
                .iter()
                .all(|s| s.outward.angle(&l.outward) >= separation)
            {
                seeds.push(l);
            }
        }
        let mut refined: Vec<Line> = Vec::new();
        for s in seeds {
            let l = self.refine(s)?;
            if refined
                .iter()
                .all(|r| r.outward.angle(&l.outward) >= separation)
            {
                refined.push(l);
            }
        }
        refined.sort_by(|a, b| b.score().total_cmp(&a.score()));
        refined.truncate(self.options.runners_up + 1);
        Ok((refined, grid.len()))
    }
}
