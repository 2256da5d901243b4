//! `lfm view`: the window.
use anyhow::Result;

#[derive(clap::Args)]
pub struct ViewArgs {
    /// The archive: a file or an http:// URL.
    pub archive: String,
}

pub fn run(_a: ViewArgs) -> Result<()> {
    anyhow::bail!("not yet")
}
