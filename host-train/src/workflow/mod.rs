//! The commands' orchestration, as library calls: what `magloc train`,
//! `export`, `simulate`, `demo`, `predict` and `eval` do, step by step, so that
//! tests and other front ends run the same sequence. Each takes an options
//! struct and a writer for the summary (`summary`) the CLI prints on stdout; progress
//! goes to stderr.

pub mod demo;
pub mod evaluate;
pub mod export;
pub mod simulate;
pub mod survey;
pub mod train;
