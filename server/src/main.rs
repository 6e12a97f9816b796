use clap::Parser;

fn main() -> std::process::ExitCode {
    // Structured logs on stderr; `RUST_LOG` overrides the level (default
    // info). The DDS library logs through `log`, forwarded here: its errors
    // only, its warnings are about socket buffer sizes at every start.
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,tower_http=warn,rustdds=error"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let cli = ilc_console::cli::Cli::parse();
    match ilc_console::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
