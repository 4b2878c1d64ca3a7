//! The `iziman` program; everything it does lives in `iziman::cli`.

fn main() -> std::process::ExitCode {
    iziman::cli::main()
}
