//! Developer tools of skyloc, outside the published crate: the oracle bridges
//! that the Python tests in `tests/oracle/` drive (one JSON request on stdin,
//! one JSON answer on stdout), the native inference benchmark and the writer
//! of the fuzz targets' seed corpus. Each is a binary in `src/bin/`.

pub mod oracle_io;
