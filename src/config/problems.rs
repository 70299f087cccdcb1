//! A manifest's problems: each with its key path, where its value came from, and what is allowed.

#[allow(unused_imports)]
use super::*;

/// One problem: the key path, where its value came from, and what is wrong.
#[derive(Clone, Debug)]
pub struct Problem {
    pub path: String,
    pub source: String,
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {} (from {})", self.path, self.message, self.source)
    }
}

/// Every problem found in a manifest.
#[derive(Debug)]
pub struct Problems(pub Vec<Problem>);

impl fmt::Display for Problems {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "the manifest has {} problem(s):", self.0.len())?;
        for p in &self.0 {
            writeln!(f, "  - {p}")?;
        }
        Ok(())
    }
}
impl std::error::Error for Problems {}
