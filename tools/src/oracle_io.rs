//! The oracle bridges' shared protocol: one JSON request on stdin, one JSON
//! answer on stdout; a library error becomes `{"error", "kind"}` (exit 0) so
//! the Python test can assert on it.

use std::io::Read;

use serde::de::DeserializeOwned;
use serde_json::{json, Value};

/// Reads the request, answers it with `run`, prints the answer.
pub fn serve<R: DeserializeOwned>(
    run: impl Fn(&R) -> skyloc::Result<Value>,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut input = String::new();
    std::io::stdin().read_to_string(&mut input)?;
    let req: R = serde_json::from_str(&input)?;
    let out = run(&req).unwrap_or_else(|e| json!({ "error": e.to_string(), "kind": e.kind() }));
    println!("{out}");
    Ok(())
}
