//! The `knowdemo` command line.

fn main() -> std::process::ExitCode {
    knowdemo::cli::main()
}
