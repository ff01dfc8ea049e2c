//! CT imaging for otodrill (paper sec. 4.2, 6.3, 6.4): volumes, automatic fiducial
//! localisation, drilled-channel measurement and post-drill evaluation.
//!
//! # Conventions
//!
//! - Every coordinate is **LPS millimetres** ([`otodrill_geometry::IMAGE_SPACE`]: x toward the
//!   patient's Left, y Posterior, z Superior), converted at the file boundary. NIfTI world
//!   space is RAS: its affine has its x and y rows negated on reading and writing. NRRD files
//!   in RAS or LAS are converted likewise; we write NRRD in `left-posterior-superior`.
//! - A [`Volume`] holds `f32` voxels (the file's rescale applied, so CT values are HU),
//!   first index fastest, and `lps_from_index`, the 4x4 affine from a voxel index (voxel
//!   centres at integers) to LPS mm; it may be oblique, anisotropic and left-handed.
//! - Errors are [`ImagingError`] values naming the file; bad files never panic.
//!
//! # Modules
//!
//! | module | what |
//! |---|---|
//! | [`volume`] | [`Volume`] and [`affine`] |
//! | [`nifti`] | NIfTI-1 `.nii` / `.nii.gz` read (sform, else qform, else pixdim; any byte order; u8..f64; slope/intercept) and write (float32, sform = qform, codes 1) |
//! | [`nrrd`] | NRRD `.nrrd` / `.nhdr` read (raw, gzip, text; LPS/RAS/LAS; space directions/origin; detached data) and write |
//! | [`io`] | [`read_volume`] / [`write_volume`] by file extension |
//! | [`localise`] | spherical fiducials: threshold, connected components, rejection, subvoxel refinement, quality |
//! | [`channel`] | a drilled channel's axis (line fit) and end in a post-drill volume |
//! | [`evaluate`] | pre/post registration by the spheres (paired by distances), target and axis errors per trajectory |
//! | [`slice`] | oblique slices: a plane's 2-D frame, projection of 3-D points, trilinear resampling |
//! | [`synth`] | synthetic CT: partial-volume shapes and Gaussian noise (tests, benchmarks, the world simulator) |
//! | [`dtype`], [`gz`] | stored voxel types; gzip |
//!
//! Points and plans are read and written as 3D Slicer markups by `otodrill_formats::markups`
//! (fiducial lists; one `Line` per trajectory, point 0 entry, point 1 target).
//!
//! **DICOM is not read**: the maintained crates (`dicom-object`, `dicom-pixeldata`) are heavy
//! to build; convert a series to NIfTI or NRRD with 3D Slicer or `dcm2niix` (both keep the
//! orientation), which also sorts slices and applies the rescale.

pub mod channel;
pub mod dtype;
pub mod error;
pub mod evaluate;
pub mod gz;
pub mod io;
pub mod localise;
pub mod nifti;
pub mod nrrd;
pub mod slice;
pub mod synth;
pub mod volume;

pub use error::ImagingError;
pub use io::{VolumeFormat, read_volume, write_volume};
pub use volume::{Volume, affine};
