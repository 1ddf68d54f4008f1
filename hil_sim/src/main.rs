//! `hil-sim`: hardware-in-the-loop runner (issue 5).
fn main() -> std::process::ExitCode {
    eprintln!("hil-sim: not implemented yet (issue 5)");
    std::process::ExitCode::FAILURE
}
