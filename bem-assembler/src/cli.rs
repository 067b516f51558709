//! What both command-line programs share.

/// Prints an error for a user, each cause of the chain once (our error types already show
/// their source in their message), without a backtrace, and returns the failure exit code.
pub fn report(e: &anyhow::Error) -> std::process::ExitCode {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg = format!("{msg}: {c}");
        }
    }
    eprintln!("error: {msg}");
    std::process::ExitCode::FAILURE
}
