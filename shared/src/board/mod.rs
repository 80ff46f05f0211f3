//! What only a board (or a host that predicts one) needs, behind the
//! `board` feature: the sensor drivers' conversions and the LSM6DSL's
//! registers, the replayer that serves a recorded trace as the board's I2C
//! sensors, and the board/host contract (the fix line, the replayer's
//! arguments, the fault spans).

pub mod contract;
pub mod replay;
pub mod sensors;
