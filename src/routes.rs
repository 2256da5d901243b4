//! lfm-serve's URL scheme, named once: the server routes by it, the client
//! builds URLs from it, and `web/routes.js` mirrors [`TEMPLATES`] (a test
//! reads that file and compares).

/// Each route as a template: `{name}` is an archive's name (its file name
/// without `.lfm`), percent-encoded where it goes into a URL.
pub const TEMPLATES: [(&str, &str); 6] = [
    ("health", HEALTH),
    ("list", LIST),
    ("file", FILE),
    ("manifest", MANIFEST),
    ("stream", STREAM),
    ("poster", POSTER),
];

/// An archive's file, as plain bytes with ranges.
const FILE: &str = "/archives/{name}.lfm";
/// An archive's manifest (JSON).
const MANIFEST: &str = "/api/archives/{name}";
/// An archive's progressive stream.
const STREAM: &str = "/api/archives/{name}/stream";
/// An archive's poster image (from its manifest).
const POSTER: &str = "/api/archives/{name}/poster";

/// Health check: 200 while the server runs.
pub const HEALTH: &str = "/healthz";
/// The archive list (JSON).
pub const LIST: &str = "/api/archives";
/// Where archive files are served, as plain files with byte ranges.
pub const FILE_PREFIX: &str = "/archives/";
/// An archive file's extension.
pub const EXT: &str = ".lfm";

/// The router's patterns of the templates that take a name: axum captures
/// whole path segments, so the file route captures `NAME.lfm` as `{file}`.
pub mod pattern {
    /// [`super::file`]'s.
    pub const FILE: &str = "/archives/{file}";
    /// [`super::manifest`]'s.
    pub const MANIFEST: &str = "/api/archives/{name}";
    /// [`super::stream`]'s.
    pub const STREAM: &str = "/api/archives/{name}/stream";
    /// [`super::poster`]'s.
    pub const POSTER: &str = "/api/archives/{name}/poster";
}

/// The path of archive `name`'s file.
pub fn file(name: &str) -> String {
    FILE.replace("{name}", name)
}

/// The path of archive `name`'s manifest.
pub fn manifest(name: &str) -> String {
    MANIFEST.replace("{name}", name)
}

/// The path of archive `name`'s progressive stream.
pub fn stream(name: &str) -> String {
    STREAM.replace("{name}", name)
}

/// The path of archive `name`'s poster.
pub fn poster(name: &str) -> String {
    POSTER.replace("{name}", name)
}

/// A file URL `BASE/archives/NAME.lfm` split into `BASE` and `NAME`
/// (`None` for any other URL).
pub fn split_file_url(url: &str) -> Option<(&str, &str)> {
    let (base, file) = url.rsplit_once(FILE_PREFIX)?;
    let name = file.strip_suffix(EXT)?;
    (!name.is_empty() && !name.contains(['/', '?', '#'])).then_some((base, name))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_router_patterns_are_the_templates() {
        assert_eq!(file("NAME"), pattern::FILE.replace("{file}", "NAME.lfm"));
        assert_eq!(manifest("{name}"), pattern::MANIFEST);
        assert_eq!(stream("{name}"), pattern::STREAM);
        assert_eq!(poster("{name}"), pattern::POSTER);
        assert_eq!(file("a"), format!("{FILE_PREFIX}a{EXT}"));
        assert_eq!(
            split_file_url("http://h:1/x/archives/demo.lfm"),
            Some(("http://h:1/x", "demo"))
        );
        assert_eq!(split_file_url("http://h/archives/a/b.lfm"), None);
        assert_eq!(split_file_url("http://h/archives/.lfm"), None);
    }

    /// `web/routes.js` holds the same templates, so the web viewer and the
    /// server cannot drift apart.
    #[test]
    fn the_web_viewer_has_the_same_routes() {
        let js =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/web/routes.js")).unwrap();
        for (kind, template) in TEMPLATES {
            let want = format!("{kind}: '{template}'");
            assert!(js.contains(&want), "web/routes.js lacks {want}");
        }
        let count = js.matches(": '/").count();
        assert_eq!(
            count,
            TEMPLATES.len(),
            "web/routes.js has routes the server lacks"
        );
    }
}
