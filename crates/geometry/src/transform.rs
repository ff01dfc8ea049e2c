//! `a_T_b`: a rigid transform that maps coordinates in frame `B` to frame `A`, with both frames
//! in its type (the paper's eq. 2, 3, 5 and 6 are products and inverses of these).

use std::fmt;
use std::marker::PhantomData;
use std::ops::Mul;

use nalgebra::{Isometry3, Matrix4, Point3, Translation3, UnitQuaternion, Vector3};

use crate::frames::Frame;
use crate::pose::{self, GeometryError};

/// `A_T_B`: maps a point given in frame `B` to frame `A` (millimetres).
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
pub struct Transform<A: Frame, B: Frame> {
    iso: Isometry3<f64>,
    frames: PhantomData<fn() -> (A, B)>,
}

impl<A: Frame, B: Frame> Clone for Transform<A, B> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<A: Frame, B: Frame> Copy for Transform<A, B> {}

impl<A: Frame, B: Frame> PartialEq for Transform<A, B> {
    fn eq(&self, other: &Self) -> bool {
        self.iso == other.iso
    }
}

impl<A: Frame, B: Frame> fmt::Debug for Transform<A, B> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}_T_{}{:?}",
            A::NAME,
            B::NAME,
            pose::to_pose7(&self.iso)
        )
    }
}

impl<A: Frame, B: Frame> Transform<A, B> {
    /// The identity: frames `A` and `B` coincide.
    pub fn identity() -> Self {
        Self::from_isometry(Isometry3::identity())
    }

    pub fn from_isometry(iso: Isometry3<f64>) -> Self {
        Self {
            iso,
            frames: PhantomData,
        }
    }

    /// From the origin of `B` expressed in `A` (mm) and the rotation of `B` relative to `A`.
    pub fn from_parts(translation_mm: Vector3<f64>, rotation: UnitQuaternion<f64>) -> Self {
        Self::from_isometry(Isometry3::from_parts(
            Translation3::from(translation_mm),
            rotation,
        ))
    }

    pub fn isometry(&self) -> &Isometry3<f64> {
        &self.iso
    }

    /// The origin of `B` expressed in `A`, mm.
    pub fn translation_mm(&self) -> Vector3<f64> {
        self.iso.translation.vector
    }

    pub fn rotation(&self) -> UnitQuaternion<f64> {
        self.iso.rotation
    }

    /// `(a_T_b)^-1 = b_T_a`.
    pub fn inverse(&self) -> Transform<B, A> {
        Transform::from_isometry(self.iso.inverse())
    }

    /// Eq. 2: a point in `B` expressed in `A`.
    pub fn transform_point(&self, p_in_b: &Point3<f64>) -> Point3<f64> {
        self.iso.transform_point(p_in_b)
    }

    /// A direction in `B` expressed in `A` (rotation only).
    pub fn transform_vector(&self, v_in_b: &Vector3<f64>) -> Vector3<f64> {
        self.iso.transform_vector(v_in_b)
    }

    /// Eq. 2's homogeneous matrix.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        pose::to_matrix(&self.iso)
    }

    /// From a homogeneous matrix; see [`pose::from_matrix`] for what is refused.
    pub fn from_matrix(m: &Matrix4<f64>) -> Result<Self, GeometryError> {
        pose::from_matrix(m).map(Self::from_isometry)
    }

    /// Row-major nested rows, the layout of our JSON files.
    pub fn to_rows(&self) -> [[f64; 4]; 4] {
        pose::matrix_rows(&self.to_matrix())
    }

    pub fn from_rows(rows: &[[f64; 4]; 4]) -> Result<Self, GeometryError> {
        Self::from_matrix(&pose::matrix_from_rows(rows))
    }

    /// Eq. 1: `[x, y, z, q0, qx, qy, qz]`.
    pub fn to_pose7(&self) -> [f64; 7] {
        pose::to_pose7(&self.iso)
    }

    pub fn from_pose7(p: [f64; 7]) -> Result<Self, GeometryError> {
        pose::from_pose7(p).map(Self::from_isometry)
    }

    /// The label `a_T_b` of this transform.
    pub fn label() -> String {
        format!("{}_T_{}", A::NAME, B::NAME)
    }

    /// Gives the same numbers other frame names. Only for a device or file boundary, where the
    /// workstation learns which marker a raw pose belongs to.
    pub fn relabel<C: Frame, D: Frame>(self) -> Transform<C, D> {
        Transform::from_isometry(self.iso)
    }
}

/// Composition: `a_T_b * b_T_c = a_T_c`. The shared frame must match, or it does not compile.
impl<A: Frame, B: Frame, C: Frame> Mul<Transform<B, C>> for Transform<A, B> {
    type Output = Transform<A, C>;
    fn mul(self, rhs: Transform<B, C>) -> Transform<A, C> {
        Transform::from_isometry(self.iso * rhs.iso)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::{Cam, Pat, Tcp, Tool};
    use approx::assert_relative_eq;

    #[test]
    fn composition_follows_the_paper_subscripts() {
        // The tool marker sits 100 mm along cam x, turned 90 degrees about z; the tip is 50 mm
        // along the tool's own x axis, so in the camera it lies 50 mm along cam y from the marker.
        let cam_t_tool: Transform<Cam, Tool> = Transform::from_parts(
            Vector3::new(100.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        let tool_t_tcp: Transform<Tool, Tcp> =
            Transform::from_parts(Vector3::new(50.0, 0.0, 0.0), UnitQuaternion::identity());
        let cam_t_tcp = cam_t_tool * tool_t_tcp;
        assert_relative_eq!(
            cam_t_tcp.translation_mm(),
            Vector3::new(100.0, 50.0, 0.0),
            epsilon = 1e-12
        );
        let back: Transform<Tcp, Cam> = cam_t_tcp.inverse();
        let origin = back.transform_point(&Point3::new(100.0, 50.0, 0.0));
        assert_relative_eq!(origin.coords.norm(), 0.0, epsilon = 1e-12);
        assert_eq!(Transform::<Cam, Pat>::label(), "cam_T_pat");
    }
}
