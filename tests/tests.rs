//! The integration suite: one binary, a module per topic (ripgrep's layout).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod util;

mod accuracy;
mod bad_input;
mod cli;
mod conformance;
mod conventions;
mod crafted;
mod encoder;
mod factoring;
mod fidelity;
mod formats;
mod golden;
#[cfg(feature = "gpu")]
mod gpu;
mod layering;
mod loader;
mod partition;
mod parts;
mod remedies;
mod serve;
mod simulator;
mod spec_example;
mod topology;
mod trust;
mod visibility;
#[cfg(feature = "gpu")]
mod web;
