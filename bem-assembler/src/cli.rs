//! What both command-line programs and the job service share: errors for users.

/// An error for a user: each cause of the chain once (our error types already show their
/// source in their message), on one line, without a backtrace.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let t = c.to_string();
        if !s.contains(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        cur = c.source();
    }
    s
}

/// [`error_chain`] of a program's error. The programs print it after `error: `.
pub fn user_message(e: &anyhow::Error) -> String {
    error_chain(e.as_ref())
}
