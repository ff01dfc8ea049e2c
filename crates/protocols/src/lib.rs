//! Layer 3 of otodrill: sans-IO codecs for the devices' wire protocols. Bytes in, typed
//! messages out, and back; no sockets, threads or clocks, so every codec is tested on golden
//! bytes and fuzzed. Each module decodes and encodes both directions, so the drivers and the
//! device simulators share one codec.
//!
//! | module | protocol | covers | source |
//! |---|---|---|---|
//! | [`rsi`] | KUKA RSI Ethernet XML (UDP) | `<Rob>` (RIst, RSol, AIPos, ASPos, Delay, IPOC; any order, `Type`/`TYPE`), `<Sen>` (RKorr, AK/AKorr, Stop, IPOC echoed verbatim), absolute/relative correction modes; encoders write into the caller's buffer | KUKA's RSI manuals as quoted by ROS-I `kuka_experimental`; KUKA's `kuka-external-control-sdk` |
//! | [`mxt`] | Mitsubishi MELFA real-time external control (UDP) | the 196-byte `MXTCMD` packet, both directions, data types 0-11 (POSE/JOINT/PULSE, filtered, feedback, current) | Mitsubishi CR750/CR800 manuals (real-time external control); `tork-a/melfa_robot`, `melfa_ros2_driver` |
//! | [`ndi`] | NDI Combined API (serial, Vega TCP) | command framing with CRC-16/ARC, COMM baud codes, OKAY/ERRORxx/RESET/WARNING, PHSR, PHRQ, BX binary and TX ASCII replies, tool and port status, the session state machine | NDI's host library `ndicapi`; `scikit-surgerynditracker`; `sawNDITracker` |
//! | [`dtrack`] | ART DTrack2/3 ASCII (UDP) | `fr`, `ts`, `ts2`, `6dcal`, `6d` (3 or 6 location values), `6di`, `3d`; unknown lines ignored; untracked bodies | ART's `DTrackSDK` and its programmer's guide |
//! | [`igtl`] | OpenIGTLink v1/v2/v3 (TCP) | 58-byte header, v3 extended header and metadata, CRC-64/ECMA-182, TRANSFORM, POSITION, STATUS, STRING, POINT, GET_/STT_/STP_/RTS_, a streaming decoder with a body-size limit | the OpenIGTLink specification (`Documents/Protocol/*.md`) and golden messages |
//!
//! Each module's documentation names its sources in full; `docs/devices/` has one page per
//! device.
//!
//! Conventions: millimetres and radians in every type; degrees only on
//! the wire (KUKA A/B/C and axes, DTrack Euler angles, DTrack `6di` drift), converted inside the
//! codec with the Euler conventions of [`otodrill_geometry::euler`]. Quaternions are scalar
//! first (`[q0, qx, qy, qz]`); OpenIGTLink POSITION is reordered. Wire data never panics a
//! decoder: every error is a value of the module's error enum (truncated, oversize, wrong CRC,
//! garbage, NaN or infinite numbers, unknown types), and encoders refuse non-finite numbers.

pub mod dtrack;
pub mod igtl;
pub mod mxt;
pub mod ndi;
pub mod rsi;
mod text;

pub use text::InlineStr;
