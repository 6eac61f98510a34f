//! One module per subcommand; each `run` prints its output (text, or one
//! JSON object with `--json`) and returns the failure that sets the exit
//! status.

pub mod bundle;
pub mod eval;
pub mod locate;
pub mod matches;
pub mod photo;
pub mod pnp;
pub mod region;
