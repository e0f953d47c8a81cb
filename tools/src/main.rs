//! `amb`: the amb-hil command line. See `amb --help`.

fn main() -> std::process::ExitCode {
    amb_tools::cli::main()
}
