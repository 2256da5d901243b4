//! The WGSL sources (`shaders/*.wgsl`), embedded at build time. Both
//! passes read the same per-frame uniform, declared once in `frame.wgsl`
//! and prepended to each (WGSL has no include).

/// Depth pre-pass and the additive per-(group, term) passes of Eq. 8.
pub const LIGHT_FIELD: &str = concat!(
    include_str!("../../../shaders/frame.wgsl"),
    include_str!("../../../shaders/light_field.wgsl")
);

/// The accumulated sum to linear RGB, for float and display targets.
pub const RESOLVE: &str = concat!(
    include_str!("../../../shaders/frame.wgsl"),
    include_str!("../../../shaders/resolve.wgsl")
);

/// Every shader as the device compiles it, by file name (the naga test
/// validates each).
pub const ALL: &[(&str, &str)] = &[("light_field.wgsl", LIGHT_FIELD), ("resolve.wgsl", RESOLVE)];
