fn main() {
    std::process::exit(gridfuse::cli::main());
}
