//! What both command-line programs share.

/// An error for a user: each cause of the chain once (our error types already show their
/// source in their message), without a backtrace. The programs print it after `error: `.
pub fn user_message(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg = format!("{msg}: {c}");
        }
    }
    msg
}
