//! The host side of magloc: the commands behind the `magloc` binary.
//!
//! Everything numeric is computed by `magloc-shared`, the same code the
//! firmware runs; this crate reads files, writes files and reports errors
//! that name the file, the line and the field.

pub mod align;
pub mod atomic;
pub mod attitude;
pub mod board;
pub mod calibrate;
pub mod checkpoint;
pub mod choose;
pub mod config;
pub mod dataset;
pub mod eval;
pub mod fit;
pub mod flash;
pub mod floor;
pub mod geo;
pub mod images;
pub mod import;
pub mod inference;
pub mod keys;
pub mod knn;
pub mod landmarks;
pub mod model;
pub mod pathfilter;
pub mod placefilter;
pub mod places;
pub mod plot;
pub mod quantize;
pub mod recognise;
pub mod report;
pub mod sim;
pub mod site;
pub mod split;
pub mod training;
pub mod workflow;
