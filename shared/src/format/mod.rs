//! What crosses a wire or sits in flash, with its checks and its errors:
//! the CRC, recorded traces (whole or as a stream), the weight file, and the
//! board's two weight slots. Byte layouts: `docs/trace-format.md`,
//! `docs/weight-format.md`.
//!
//! The weight file holds the parameters of the pipeline's stages (the
//! calibration, the alignment, the path filter's map, the self-test's
//! record) in the types those stages define; nothing here runs them.

pub mod crc;
pub mod release;
pub mod signature;
pub mod slots;
pub mod trace;
pub mod trace_stream;
pub mod weights;
