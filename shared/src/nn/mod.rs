//! The int8 network: quantization parameters, the dense, convolution and
//! GRU kernels with i32 accumulators, the same bits on the host and on the
//! board. Builds on nothing else in the crate.

pub mod dsp;
pub mod quant;
