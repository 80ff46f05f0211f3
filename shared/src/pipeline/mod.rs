//! From a reading to a position, in the order a reading goes through it:
//! [`reading`] (what comes in), [`health`] (what is dropped), [`calibration`],
//! [`attitude`] (the field in the world frame), [`alignment`] (onto the map's
//! sensor), [`motion`] (the IMU's cues), then [`locator`], which holds the
//! window and calls the stages: at every step the images and levels
//! ([`window`]), the int8 network and the heads ([`heads`]), fused with the
//! [`pathfilter`]; or, without a network, the [`placefilter`] or the floor
//! localiser. [`selftest`] runs a
//! weight file's stored check through the same pipeline.
//!
//! Beside the windows, for walks off the survey's paths: [`pdr`] (steps and
//! their heading), [`floormap`] (the field over the floor with its
//! uncertainty, and where one can walk) and [`particles`] (the filter over
//! them); [`baro`], the barometer's height since the walk began.
//!
//! [`locator::Locator`] is where a firmware author starts.

pub mod alignment;
pub mod attitude;
pub mod baro;
pub mod calibration;
pub mod fastmath;
pub mod floormap;
pub mod heads;
pub mod health;
pub mod locator;
pub mod motion;
pub mod particles;
pub mod pathfilter;
pub mod pdr;
pub mod placefilter;
pub mod reading;
pub mod selftest;
pub mod window;
