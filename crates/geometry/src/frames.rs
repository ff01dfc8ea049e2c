//! The coordinate frames of the system as zero-sized types (see `docs/architecture.md`).
//!
//! They only exist as type parameters of [`crate::Transform`], so that `cam_T_tool * tcp_T_img`
//! is a compile error instead of a wrong drill path.

/// A named coordinate frame.
pub trait Frame: 'static {
    /// The short name used in `a_T_b` labels and files.
    const NAME: &'static str;
}

macro_rules! frames {
    ($($(#[$doc:meta])* $ty:ident => $name:literal;)*) => {
        $(
            $(#[$doc])*
            #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
            pub enum $ty {}
            impl Frame for $ty {
                const NAME: &'static str = $name;
            }
        )*
    };
}

frames! {
    /// The optical tracker (camera).
    Cam => "cam";
    /// The tracked marker on the robot base (the paper's `rob`, sec. 4).
    Rob => "rob";
    /// The robot's kinematic base: the controller reports poses and takes corrections in it.
    Base => "base";
    /// The robot's end effector (wrist centre / flange frame of the controller).
    Ee => "ee";
    /// The tracked marker on the drill.
    Tool => "tool";
    /// The tool centre point: the drill tip, z along the shaft toward the tip.
    Tcp => "tcp";
    /// The tracked marker on the patient (or phantom).
    Pat => "pat";
    /// The CT image, in [`crate::IMAGE_SPACE`] (LPS) millimetres.
    Img => "img";
    /// The tracked pointer used to touch fiducials and calibration balls.
    Pointer => "pointer";
    /// Vanderbilt's tracked calibration marker with a detent (sec. 4.3).
    Detent => "detent";
    /// Any tracked marker before the workstation knows its role (the tracker's raw output).
    Marker => "marker";
}
