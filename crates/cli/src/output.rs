//! JSON on stdout, in the shapes the commands promise.

use otodrill_geometry::{Frame, Transform};
use serde_json::Value;

/// A transform as nested 4x4 rows, millimetres.
pub fn matrix_json<A: Frame, B: Frame>(t: &Transform<A, B>) -> Value {
    serde_json::json!(t.to_rows())
}

/// Prints a JSON value on stdout, pretty-printed, with a trailing newline. A reader that
/// went away (`| head`) is not an error.
pub fn print(value: &Value) -> anyhow::Result<()> {
    use std::io::Write;
    let text = serde_json::to_string_pretty(value)?;
    match writeln!(std::io::stdout(), "{text}") {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}
