//! Which code this binary is: recorded with every attempt, shown by `export` and `report`.

/// The git commit the binary was built from (`-dirty` if its sources had uncommitted
/// changes), or `v<crate version>` when it was built outside a git checkout.
pub const CODE_VERSION: &str = env!("JB_CODE_VERSION");

/// The cargo profile of the build (`release`, `debug`).
pub const BUILD_PROFILE: &str = env!("JB_BUILD_PROFILE");
