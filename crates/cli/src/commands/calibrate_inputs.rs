//! The pose files `calibrate` reads, and the pairing of two of them: by timestamp (the
//! nearest sample within `--max-dt-ms`) when both have them, by row when neither has.

use std::path::Path;

use anyhow::{Context, bail};
use otodrill_algorithms::calibration::pair_by_time;
use otodrill_formats::poses::{TimedPose, read_poses};
use otodrill_geometry::{Frame, Transform};

pub(super) fn read(path: &Path) -> anyhow::Result<Vec<TimedPose>> {
    read_poses(path).with_context(|| format!("reading poses from {}", path.display()))
}

/// Corresponding samples of two pose streams.
pub(super) type Pairs<A, B, C, D> = Vec<(Transform<A, B>, Transform<C, D>)>;

/// A sample list as read from a file: each sample's timestamp, if the file has them.
pub(super) type Timed<T> = Vec<(Option<f64>, T)>;

pub(super) fn typed<A: Frame, B: Frame>(poses: &[TimedPose]) -> Vec<Transform<A, B>> {
    poses
        .iter()
        .map(|p| Transform::from_isometry(p.pose))
        .collect()
}

pub(super) fn read_timed<A: Frame, B: Frame>(
    path: &Path,
) -> anyhow::Result<Timed<Transform<A, B>>> {
    Ok(read(path)?
        .iter()
        .map(|p| (p.t_s, Transform::from_isometry(p.pose)))
        .collect())
}

/// Pairs two sample lists by timestamp when both have them (nearest within `max_dt_ms`; a
/// pair keeps the time of `a`), by row when neither has (then the i-th rows belong together).
pub(super) fn pair<T: Clone, U: Clone>(
    a: (&Path, Timed<T>),
    b: (&Path, Timed<U>),
    max_dt_ms: f64,
) -> anyhow::Result<Timed<(T, U)>> {
    if !(max_dt_ms.is_finite() && max_dt_ms >= 0.0) {
        bail!("--max-dt-ms must be a number >= 0, got {max_dt_ms}");
    }
    fn times<V>(l: &Timed<V>) -> Option<Vec<f64>> {
        l.iter().map(|(t, _)| *t).collect()
    }
    fn untimed<V>(l: &Timed<V>) -> bool {
        l.iter().all(|(t, _)| t.is_none())
    }
    let (name_a, name_b) = (a.0.display(), b.0.display());
    let pairs: Timed<(T, U)> = match (times(&a.1), times(&b.1)) {
        (Some(ta), Some(tb)) => {
            let sa: Vec<_> = ta
                .iter()
                .zip(a.1)
                .map(|(t, (_, v))| (*t, (*t, v)))
                .collect();
            let sb: Vec<_> = tb.iter().zip(b.1).map(|(t, (_, v))| (*t, v)).collect();
            let paired = pair_by_time(&sa, &sb, max_dt_ms * 1e-3);
            paired
                .into_iter()
                .map(|((t, x), y)| (Some(t), (x, y)))
                .collect()
        }
        _ if !(untimed(&a.1) && untimed(&b.1)) => {
            bail!("{name_a} and {name_b}: either both lists have timestamps (t_s) or neither")
        }
        _ if a.1.len() != b.1.len() => bail!(
            "{name_a} has {} samples and {name_b} has {}: without timestamps the i-th rows must \
             belong together",
            a.1.len(),
            b.1.len()
        ),
        _ => {
            a.1.into_iter()
                .zip(b.1)
                .map(|((_, x), (_, y))| (None, (x, y)))
                .collect()
        }
    };
    if pairs.is_empty() {
        bail!("no samples of {name_a} and {name_b} lie within {max_dt_ms} ms of each other");
    }
    Ok(pairs)
}

pub(super) fn read_pair<A: Frame, B: Frame, C: Frame, D: Frame>(
    a: &Path,
    b: &Path,
    max_dt_ms: f64,
) -> anyhow::Result<Pairs<A, B, C, D>> {
    let pairs = pair((a, read_timed(a)?), (b, read_timed(b)?), max_dt_ms)?;
    Ok(pairs.into_iter().map(|(_, p)| p).collect())
}
