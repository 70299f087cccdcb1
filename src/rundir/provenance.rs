//! Provenance: which code, settings and machine made a result.
//!
//! Each run directory holds `provenance.json`, one segment per start or resume of the run (first
//! and last step, the binary's commit and dirty flag, rustc, CPU and its SIMD/AMX flags, the
//! matmul kernel path, threads, host, start and end time, median steps/s). The tables carry the
//! run's identity and each row's commit as columns, and checkpoints name their format and
//! kernel path.

use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Checkpoint format: 2 since the reference critic (reference §3.3: a at the input and after
/// the first layer) changed the hiro networks.
pub const CHECKPOINT_FORMAT: u64 = 2;

/// The binary's build: commit, dirty flag, crate version, rustc.
pub struct Build {
    pub commit: &'static str,
    pub dirty: bool,
    pub version: &'static str,
    pub rustc: &'static str,
}

pub fn build() -> Build {
    Build {
        commit: env!("GSBUILD_COMMIT"),
        dirty: env!("GSBUILD_DIRTY") == "true",
        version: env!("CARGO_PKG_VERSION"),
        rustc: env!("GSBUILD_RUSTC"),
    }
}

/// The commit as the tables write it: `<sha>` or `<sha>+dirty`.
pub fn commit_label() -> String {
    let b = build();
    label(b.commit, b.dirty)
}

fn label(commit: &str, dirty: bool) -> String {
    if dirty { format!("{commit}+dirty") } else { commit.to_string() }
}

/// The matmul path the numbers come from: gemm's AVX-512 kernels (`x86-v4`) where the CPU has
/// them, else its AVX2/FMA ones, else scalar. Results differ in the last bits across paths.
pub fn kernel() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            return "avx512";
        }
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            return "avx2";
        }
    }
    "scalar"
}

/// CPU model and the SIMD/AMX flags that matter here, from /proc/cpuinfo (Linux).
pub fn cpu() -> (String, Vec<String>) {
    let text = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |name: &str| {
        text.lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == name))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    };
    let model = field("model name").unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let have: Vec<String> = field("flags").unwrap_or_default().split_whitespace().map(String::from).collect();
    let wanted = ["avx2", "fma", "avx512f", "avx512bw", "avx512_bf16", "amx_tile", "amx_bf16", "amx_int8"];
    (model, wanted.iter().filter(|w| have.iter().any(|h| h == *w)).map(|w| w.to_string()).collect())
}

pub fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

pub fn now() -> String {
    humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string()
}

/// One start or resume of a run.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Segment {
    pub first_step: u64,
    pub last_step: u64,
    pub commit: String,
    pub dirty: bool,
    pub version: String,
    pub rustc: String,
    pub cpu: String,
    pub cpu_flags: Vec<String>,
    pub kernel: String,
    /// Threads the run may use (2 where agent or representation runs `parallel`).
    pub threads: usize,
    /// The kernel path of each precision setting (`agent.precision` → `amx-bf16`, …); empty
    /// in segments written before precision settings existed (all f32).
    #[serde(default)]
    pub precision: std::collections::BTreeMap<String, String>,
    pub host: String,
    pub started: String,
    pub ended: String,
    /// Median of the logged steps/s of this segment (null before the first log).
    pub median_steps_per_s: Option<f64>,
    #[serde(skip)]
    pub sps: Vec<f64>,
}

/// `provenance.json` of one run directory.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Provenance {
    pub segments: Vec<Segment>,
}

impl Provenance {
    pub fn path(dir: &Path) -> std::path::PathBuf {
        dir.join("provenance.json")
    }

    /// The file of `dir`, or none yet (a run started before provenance existed has none).
    pub fn read(dir: &Path) -> anyhow::Result<Self> {
        let p = Self::path(dir);
        if !p.exists() {
            return Ok(Self::default());
        }
        let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} does not parse", p.display()))
    }

    /// Open a new segment for this process, starting at `step`.
    pub fn start_segment(
        &mut self,
        step: u64,
        threads: usize,
        precision: std::collections::BTreeMap<String, String>,
    ) {
        let b = build();
        let (cpu, cpu_flags) = cpu();
        let t = now();
        self.segments.push(Segment {
            first_step: step,
            last_step: step,
            commit: b.commit.to_string(),
            dirty: b.dirty,
            version: b.version.to_string(),
            rustc: b.rustc.to_string(),
            cpu,
            cpu_flags,
            kernel: kernel().to_string(),
            threads,
            precision,
            host: host(),
            started: t.clone(),
            ended: t,
            median_steps_per_s: None,
            sps: Vec::new(),
        });
    }

    /// Move the open segment to `step`, with one more steps/s sample if given.
    pub fn advance(&mut self, step: u64, sps: Option<f64>) {
        if let Some(s) = self.segments.last_mut() {
            s.last_step = step;
            s.ended = now();
            if let Some(v) = sps.filter(|v| v.is_finite()) {
                s.sps.push(v);
                let mut v = s.sps.clone();
                v.sort_by(|a, b| a.total_cmp(b));
                let n = v.len();
                s.median_steps_per_s =
                    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) });
            }
        }
    }

    /// The commit label (`sha[+dirty]`) of the segment that produced step `step`: the last one
    /// that started before it (a resume from a checkpoint redoes every step after its start).
    pub fn commit_at(&self, step: u64) -> String {
        self.segments
            .iter()
            .rev()
            .find(|s| s.first_step < step)
            .map(|s| label(&s.commit, s.dirty))
            .unwrap_or_else(|| "unknown (before provenance)".into())
    }

    /// Every distinct commit label, in order of first use.
    pub fn commits(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for s in &self.segments {
            let c = label(&s.commit, s.dirty);
            if !out.contains(&c) {
                out.push(c);
            }
        }
        out
    }

    /// Write atomically (temp file, then rename).
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let p = Self::path(dir);
        Ok(goalspace_core::fsx::write_bytes_atomic(&p, serde_json::to_string_pretty(self)?.as_bytes())?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_map_steps_to_their_commit() {
        let mut p = Provenance::default();
        p.start_segment(0, 1, Default::default());
        p.advance(100, Some(10.0));
        p.advance(200, Some(30.0));
        p.advance(300, Some(20.0));
        assert_eq!(p.segments[0].median_steps_per_s, Some(20.0));
        p.start_segment(200, 2, Default::default()); // resumed from the 200-step checkpoint by another binary
        p.segments[1].commit = "other".into();
        p.segments[1].dirty = false;
        p.advance(400, None);
        assert_eq!(p.commit_at(150), commit_label());
        assert_eq!(p.commit_at(250), "other", "steps redone after a resume belong to the new segment");
        assert_eq!(p.commit_at(400), "other");
        assert_eq!(p.commits().len(), 2);
        assert!(Provenance::default().commit_at(5).starts_with("unknown"));
    }

    #[test]
    fn the_build_names_its_commit_and_compiler() {
        let b = build();
        assert!(b.rustc.starts_with("rustc "), "{}", b.rustc);
        assert!(b.commit.len() == 40 || b.commit.starts_with("unknown"), "{}", b.commit);
        assert!(["avx512", "avx2", "scalar"].contains(&kernel()));
    }
}
