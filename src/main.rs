//! `goalspace`: the command line, with every built-in plugin.

fn main() -> std::process::ExitCode {
    goalspace::main_with(goalspace::registry())
}
