//! What every handler shares: the served folder. A leaf file, so that the
//! router (which makes it) and the handlers (which read it) need not import
//! each other for it.

use super::library::Library;
use std::sync::Arc;

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    pub(super) library: Arc<Library>,
}
