//! The training metrics' window: the sink the plugins write into between log rows.

#[allow(unused_imports)]
use super::*;

/// Running means of named metrics over one logging window.
#[derive(Default, Clone, Serialize, Deserialize)]
pub struct Window {
    pub(crate) entries: Vec<(String, f64, u64)>,
}

impl MetricSink for Window {
    fn record(&mut self, name: &'static str, value: f64) {
        match self.entries.iter_mut().find(|e| e.0 == name) {
            Some(e) => {
                e.1 += value;
                e.2 += 1;
            }
            None => self.entries.push((name.to_string(), value, 1)),
        }
    }
}

impl Window {
    pub fn drain_means(&mut self) -> Vec<(String, f64)> {
        let out = self.entries.iter().filter(|e| e.2 > 0).map(|e| (e.0.clone(), e.1 / e.2 as f64)).collect();
        for e in &mut self.entries {
            e.1 = 0.0;
            e.2 = 0;
        }
        out
    }
}
