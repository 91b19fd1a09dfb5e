//! What the table benches share.

/// The comma-separated list in the environment variable `name`, or `default`.
pub fn list<T: std::str::FromStr>(name: &str, default: &str) -> Vec<T> {
    std::env::var(name)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .map(|s| {
            s.trim()
                .parse()
                .unwrap_or_else(|_| panic!("{name}: cannot read {s:?}"))
        })
        .collect()
}
