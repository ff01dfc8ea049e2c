//! Layer 1 of otodrill: poses, quaternions, frames and the rotation conventions of the devices.
//!
//! Pure math, no I/O. Conventions (also in `docs/architecture.md`):
//!
//! - units are millimetres and radians; degrees appear only in the named device conventions of
//!   [`euler`];
//! - `a_T_b` ([`Transform<A, B>`]) maps coordinates in frame `b` to frame `a`, so
//!   `cam_T_tool * tool_T_tcp` is `cam_T_tcp` and a frame mix-up does not compile;
//! - quaternions in our own files are scalar first, `[q0, qx, qy, qz]` (the paper's eq. 1);
//! - images, plans and fiducials use one anatomical convention inside otodrill:
//!   [`IMAGE_SPACE`] (LPS, as DICOM and 3D Slicer's markup files); readers convert at the file
//!   boundary.

pub mod euler;
pub mod frames;
pub mod pose;
pub mod quaternion;
pub mod transform;

pub use frames::{Base, Cam, Detent, Ee, Frame, Img, Marker, Pat, Pointer, Rob, Tcp, Tool};
pub use pose::GeometryError;
pub use transform::Transform;

pub use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, UnitQuaternion, Vector3};

/// The anatomical convention of every image-space coordinate inside otodrill: x toward the
/// patient's Left, y toward Posterior, z toward Superior. File readers convert to it
/// (RAS files negate x and y).
pub const IMAGE_SPACE: &str = "LPS";
