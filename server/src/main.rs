use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = ilc_console::cli::Cli::parse();
    match ilc_console::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
