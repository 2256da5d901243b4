//! Progress bars on stderr, or hidden ones.

pub(super) fn progress(on: bool, len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = if on {
        indicatif::ProgressBar::new(len)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{what:<16} {{bar:40}} {{pos}}/{{len}} eta {{eta}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}
