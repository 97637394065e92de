//! What every command shares: option groups, progress bars, the environment's help.

use std::io::IsTerminal;

use clap::Args as ClapArgs;
use indicatif::{ProgressBar, ProgressStyle};

/// `-q, --quiet`: no progress bar.
#[derive(Debug, Clone, Copy, Default, ClapArgs)]
pub struct QuietArg {
    /// Hide the progress bar (it is hidden anyway when standard error is not a terminal).
    #[arg(long, short)]
    pub quiet: bool,
}

/// `-v, --verbose`: name the GPU adapter and print progress details.
#[derive(Debug, Clone, Copy, Default, ClapArgs)]
pub struct VerboseArg {
    /// Name the GPU adapter and print details of the work on standard error.
    #[arg(long, short)]
    pub verbose: bool,
}

/// A progress bar of `len` steps on standard error, labelled `what`; hidden with
/// `--quiet` or when standard error is not a terminal (a pipe, a file, CI).
pub fn progress_bar(len: u64, quiet: bool, what: &str) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(&format!(
            "{what} [{{bar:30}}] {{pos}}/{{len}} {{msg}} {{elapsed}} eta {{eta}}"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb
}

/// The environment variables, shown at the end of `gridfuse --help` and of the help of
/// every command that can use the GPU.
pub const ENV_HELP: &str = "\
Environment:
  WGPU_BACKEND=vulkan|gl|...    graphics APIs to look for a GPU adapter in (default: all)
  WGPU_ADAPTER_NAME=SUBSTRING   pick the adapter whose name contains it, any case
                                (e.g. llvmpipe: Mesa's lavapipe, the CPU Vulkan driver)
  WGPU_POWER_PREF=low|high      otherwise prefer a low-power or a high-performance adapter
  NODEVICE_SELECT=1             turn off Mesa's device-select layer; gridfuse sets it for
                                itself when XDG_RUNTIME_DIR is unset or not a folder, where
                                the layer only prints warnings
  GRIDFUSE_PEAK_MEMORY=1        print the peak resident memory on standard error at the end

Exit status: 0 done; 1 an error (the message names the file, line and field); 2 a command
line clap cannot parse (or `eval --check` below its quality floor).";
