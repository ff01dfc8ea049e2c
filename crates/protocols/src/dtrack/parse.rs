//! Line and block parsing (`[...]` blocks, as DTrackSDK's `string_get_block`).

use super::{Body, DtrackError, Frame, InertialBody, InertialState, Marker, Ts2};

type Result<T> = std::result::Result<T, DtrackError>;

/// Parses one datagram.
pub fn decode(datagram: &[u8]) -> Result<Frame> {
    if datagram.len() > super::MAX_DATAGRAM {
        return Err(DtrackError::Oversize(datagram.len()));
    }
    let text = std::str::from_utf8(datagram).map_err(|_| DtrackError::NotAscii)?;
    if !text.is_ascii() {
        return Err(DtrackError::NotAscii);
    }
    let mut f = Frame::default();
    for line in text
        .split(['\r', '\n'])
        .map(str::trim)
        .filter(|l| !l.is_empty())
    {
        let (id, rest) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
        parse_line(&mut f, id, rest.trim_start())?;
    }
    Ok(f)
}

fn parse_line(f: &mut Frame, id: &str, rest: &str) -> Result<()> {
    match id {
        "fr" => set(&mut f.frame_counter, "fr", int(rest, "fr")?),
        "ts" => set(&mut f.timestamp_s, "ts", real(rest, "ts")?),
        "ts2" => set(&mut f.ts2, "ts2", ts2(rest)?),
        "6dcal" => set(&mut f.calibrated_bodies, "6dcal", int(rest, "6dcal")?),
        "6d" => once_list(&mut f.bodies, "6d", records(rest, "6d", 3, body)?),
        "6di" => once_list(&mut f.inertial, "6di", records(rest, "6di", 3, inertial)?),
        "3d" => once_list(&mut f.markers, "3d", records(rest, "3d", 2, marker)?),
        _ => {
            f.unknown_lines = f.unknown_lines.saturating_add(1);
            Ok(())
        }
    }
}

fn set<T>(slot: &mut Option<T>, line: &'static str, v: T) -> Result<()> {
    if slot.is_some() {
        return Err(DtrackError::Duplicate(line));
    }
    *slot = Some(v);
    Ok(())
}

fn once_list<T>(slot: &mut Vec<T>, line: &'static str, v: Vec<T>) -> Result<()> {
    // A second line of the same kind is refused (an empty first one cannot be told apart).
    if !slot.is_empty() {
        return Err(DtrackError::Duplicate(line));
    }
    *slot = v;
    Ok(())
}

fn int<T: std::str::FromStr>(s: &str, line: &'static str) -> Result<T> {
    s.trim().parse().map_err(|_| DtrackError::Garbage(line))
}

fn real(s: &str, line: &'static str) -> Result<f64> {
    let v: f64 = s.trim().parse().map_err(|_| DtrackError::Garbage(line))?;
    if !v.is_finite() {
        return Err(DtrackError::NonFinite(line));
    }
    Ok(v)
}

fn ts2(rest: &str) -> Result<Ts2> {
    let mut it = rest.split_whitespace();
    let mut next = || it.next().ok_or(DtrackError::Truncated("ts2"));
    Ok(Ts2 {
        sec: int(next()?, "ts2")?,
        usec: int(next()?, "ts2")?,
        latency_us: int(next()?, "ts2")?,
    })
}

/// `<n> [..][..]...`: `n` records of `per` blocks each, parsed by `build`.
fn records<T>(
    rest: &str,
    line: &'static str,
    per: usize,
    build: fn(&[Vec<f64>], &'static str) -> Result<T>,
) -> Result<Vec<T>> {
    let (count, mut blocks) = rest.split_once('[').map_or((rest, ""), |(c, b)| (c, b));
    let n: usize = int(count, line)?;
    let mut out = Vec::new();
    let mut group = Vec::with_capacity(per);
    for _ in 0..n {
        group.clear();
        for _ in 0..per {
            let (inner, tail) = blocks.split_once(']').ok_or(DtrackError::Truncated(line))?;
            group.push(numbers(inner, line)?);
            blocks = tail.trim_start().strip_prefix('[').unwrap_or("");
        }
        out.push(build(&group, line)?);
    }
    Ok(out)
}

fn numbers(block: &str, line: &'static str) -> Result<Vec<f64>> {
    block.split_whitespace().map(|t| real(t, line)).collect()
}

/// The first `K` values of block `i`.
fn take<const K: usize>(g: &[Vec<f64>], i: usize, line: &'static str) -> Result<[f64; K]> {
    let b = g.get(i).ok_or(DtrackError::Truncated(line))?;
    let s = b.get(..K).ok_or(DtrackError::Truncated(line))?;
    <[f64; K]>::try_from(s).map_err(|_| DtrackError::Truncated(line))
}

fn id(v: f64, line: &'static str) -> Result<u32> {
    if v < 0.0 || v.fract() != 0.0 || v > f64::from(u32::MAX) {
        return Err(DtrackError::Garbage(line));
    }
    Ok(v as u32)
}

fn body(g: &[Vec<f64>], line: &'static str) -> Result<Body> {
    let [i, quality] = take(g, 0, line)?;
    let location_mm = take::<3>(g, 1, line)?;
    let euler_rad = take::<6>(g, 1, line)
        .ok()
        .map(|v| [v[3], v[4], v[5]].map(f64::to_radians));
    Ok(Body {
        id: id(i, line)?,
        quality,
        location_mm,
        euler_rad,
        rotation_b: take(g, 2, line)?,
    })
}

fn inertial(g: &[Vec<f64>], line: &'static str) -> Result<InertialBody> {
    let [i, st, err] = take(g, 0, line)?;
    let states = [
        InertialState::NotTracked,
        InertialState::Inertial,
        InertialState::Optical,
        InertialState::Both,
    ];
    let state = match states.get(id(st, line)? as usize) {
        Some(s) => *s,
        None => return Err(DtrackError::Garbage(line)),
    };
    Ok(InertialBody {
        id: id(i, line)?,
        state,
        drift_rad: err.to_radians(),
        location_mm: take(g, 1, line)?,
        rotation_b: take(g, 2, line)?,
    })
}

fn marker(g: &[Vec<f64>], line: &'static str) -> Result<Marker> {
    let [i, quality] = take(g, 0, line)?;
    Ok(Marker {
        id: id(i, line)?,
        quality,
        position_mm: take(g, 1, line)?,
    })
}
