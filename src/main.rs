use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = sylva::cli::Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(cli.log_filter())
        .with_writer(std::io::stderr)
        .init();
    match sylva::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // The reader of standard output has gone (`sylva render --json | head`): nothing is left
        // to say, as for any Unix tool.
        Err(e) if is_broken_pipe(&e) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
