//! `headway`: the command line of the host science side.
fn main() -> std::process::ExitCode {
    host::cli::main()
}
