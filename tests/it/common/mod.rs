//! Shared by the integration tests: running the binary, and the default run.

#![allow(dead_code)]

use std::process::Command;

use gridfuse::robot::simulator::{simulate, SimConfig};
use gridfuse::robot::IrModel;
use gridfuse::runlog::RunLog;
use gridfuse::world::World;

/// Runs the `gridfuse` binary; returns (exit code, stdout, stderr).
pub fn gridfuse(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gridfuse"))
        .args(args)
        .env("NODEVICE_SELECT", "1")
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The built-in four_boxes world and its 1000-stop run as `gridfuse map` makes it by
/// default (seed 1, UMBmark-corrected odometry, periodic correction).
pub fn default_four_boxes_run() -> (World, RunLog) {
    let world = World::builtin("four_boxes").unwrap();
    let cfg = SimConfig::default().with_umbmark().unwrap();
    let (log, _) = simulate(&world, &IrModel::default(), &cfg);
    (world, log)
}
