//! What `track` knows of the tools it serves: their names (a names file, or a system file with
//! its tracker's rate, latency and NDI tool definitions), `--rom` specs, the status names of
//! its STATUS messages, and the `--record` files.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use otodrill_devices::{Status, TimeUs};
use otodrill_drivers::igtl::plus_name;
use otodrill_drivers::ndi::RomTool;
use otodrill_drivers::url::DeviceUrl;
use otodrill_formats::poses::{CsvLayout, PoseCsvWriter, TimedPose};

/// `--record`: the valid poses of each tool, by the tool's name, each in its own CSV file
/// written as the poses come (flushed after every frame), so an interrupt loses nothing.
pub(super) struct Recording {
    dir: PathBuf,
    files: BTreeMap<String, PoseCsvWriter>,
}

impl Recording {
    /// Creates `dir` and checks that files can be made in it: an unwritable folder is an error
    /// before tracking starts, not at the end.
    pub(super) fn create(dir: &Path) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let probe = dir.join(".otodrill-write-test");
        std::fs::write(&probe, b"")
            .with_context(|| format!("{} is not writable", dir.display()))?;
        let _ = std::fs::remove_file(&probe);
        Ok(Self {
            dir: dir.to_path_buf(),
            files: BTreeMap::new(),
        })
    }

    pub(super) fn add(
        &mut self,
        tool: &str,
        at: TimeUs,
        pose: &nalgebra::Isometry3<f64>,
    ) -> anyhow::Result<()> {
        let pose = TimedPose::new(Some(at.as_secs_f64()), *pose);
        if let Some(w) = self.files.get_mut(tool) {
            return Ok(w.push(&pose)?);
        }
        let path = self.dir.join(format!("{tool}.csv"));
        let mut w = PoseCsvWriter::create(&path, CsvLayout::Pose7)?;
        w.push(&pose)?;
        self.files.insert(tool.to_string(), w);
        Ok(())
    }

    /// Hands every file's new lines to the operating system.
    pub(super) fn flush(&mut self) -> anyhow::Result<()> {
        for w in self.files.values_mut() {
            w.flush()?;
        }
        Ok(())
    }

    /// Flushes the files; the number of poses of each.
    pub(super) fn finish(mut self) -> anyhow::Result<BTreeMap<String, usize>> {
        self.flush()?;
        Ok(self
            .files
            .iter()
            .map(|(k, w)| (k.clone(), w.count()))
            .collect())
    }
}

/// Reads a names file: a flat JSON object or TOML table of strings.
pub fn read_names(path: &std::path::Path) -> anyhow::Result<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("read {}", path.display()))?;
    let names: BTreeMap<String, String> = if path.extension().is_some_and(|e| e == "toml") {
        toml::from_str(&text)
            .with_context(|| format!("{}: TOML table of strings", path.display()))?
    } else {
        serde_json::from_str(&text)
            .with_context(|| format!("{}: JSON object of strings", path.display()))?
    };
    for (k, v) in &names {
        let to_upper = v
            .as_bytes()
            .windows(3)
            .any(|w| w[0] == b'T' && w[1] == b'o' && w[2].is_ascii_uppercase());
        if v.is_empty() || v.len() > 12 || !v.chars().all(|c| c.is_ascii_alphanumeric()) || to_upper
        {
            anyhow::bail!(
                "{}: name {v:?} for {k:?} must be 1-12 ASCII letters or digits without `To` \
                 and an uppercase letter (it becomes `{v}ToTracker`: PLUS naming, and at most \
                 20 bytes, the OpenIGTLink device-name field)",
                path.display()
            );
        }
    }
    Ok(names)
}

/// What a system file contributes: tracker rate and latency, names, ROM files.
pub(super) struct FromSystem {
    pub(super) rate_hz: Option<f64>,
    pub(super) latency_us: i64,
    pub(super) names: BTreeMap<String, String>,
    pub(super) roms: Vec<RomTool>,
}

pub(super) fn from_system(spec: &std::path::Path, url: &DeviceUrl) -> anyhow::Result<FromSystem> {
    use otodrill_formats::system::{SystemConfig, TrackerId};
    let name = spec.to_string_lossy();
    let system = SystemConfig::load(&name)?;
    let ndi = matches!(url, DeviceUrl::NdiTcp { .. } | DeviceUrl::NdiSerial { .. });
    let mut out = FromSystem {
        rate_hz: Some(system.tracker.rate_hz).filter(|r| r.is_finite() && *r > 0.0),
        latency_us: (system.tracker.latency_ms * 1000.0).round() as i64,
        names: BTreeMap::new(),
        roms: Vec::new(),
    };
    for tool in &system.tools {
        let plus = plus_name(&tool.name);
        match (&tool.tracker_id, ndi) {
            (TrackerId::Number(id), false) => {
                out.names.insert(format!("Body{id}"), plus);
            }
            (TrackerId::Number(h), true) => {
                out.names.insert(format!("Tool{h:02X}"), plus);
            }
            (TrackerId::Name(rom), true) => out.roms.push(RomTool {
                path: rom.into(),
                image: Some(system.tool_definition(rom)?),
                name: Some(plus),
            }),
            (TrackerId::Name(_), false) => {
                anyhow::bail!("{}: a DTrack tool needs a numeric tracker_id", tool.name)
            }
        }
    }
    Ok(out)
}

pub(super) fn rom_tool(spec: &str) -> RomTool {
    match spec.split_once('=') {
        Some((p, n)) => RomTool {
            path: PathBuf::from(p),
            name: Some(n.to_string()),
            image: None,
        },
        None => RomTool {
            path: PathBuf::from(spec),
            name: None,
            image: None,
        },
    }
}

pub(super) fn status_name(s: Status) -> &'static str {
    match s {
        Status::Valid => "OK",
        Status::Missing => "MISSING",
        Status::OutOfVolume => "OUT_OF_VOLUME",
        Status::Stale => "STALE",
    }
}
