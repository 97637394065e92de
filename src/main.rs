fn main() {
    // Behave like a Unix tool when the reader goes away (`gridfuse ... | head -1`): end
    // quietly on SIGPIPE instead of panicking in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of one signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Before any thread starts: see gridfuse::gpu::context::quiet_device_select.
    gridfuse::gpu::context::quiet_device_select();
    std::process::exit(gridfuse::cli::main());
}
