use super::*;
use crate::config::slurm::time_minutes;
use goalspace_core::PluginConfig;

#[test]
fn slurm_time_limits_parse_and_bad_settings_are_named() {
    assert_eq!(time_minutes("90"), Some(90.0));
    assert_eq!(time_minutes("1:30"), Some(2.0));
    assert_eq!(time_minutes("2:00:00"), Some(120.0));
    assert_eq!(time_minutes("1-12"), Some(2160.0));
    assert_eq!(time_minutes("1-00:30"), Some(1470.0));
    for bad in ["", "1h", "1:2:3:4", "-5", "1-", "a-1"] {
        assert_eq!(time_minutes(bad), None, "{bad}");
    }
    let c = SlurmConfig {
        time: "1:00".into(),
        signal_lead_s: 120,
        mem: "4GB".into(),
        partition: "a b".into(),
        cpus_per_task: 0,
        extra: vec!["-N 1".into()],
        ..Default::default()
    };
    let keys: Vec<String> = c.validate().into_iter().map(|(k, _)| k).collect();
    assert_eq!(keys, ["partition", "signal_lead_s", "cpus_per_task", "mem", "extra"]);
    assert!(
        SlurmConfig { time: "2:00:00".into(), mem: "4G".into(), ..Default::default() }.validate().is_empty()
    );
    let o = sbatch_options(&SlurmConfig { partition: "cpu".into(), max_running: 4, ..Default::default() });
    assert!(
        o.contains(&"--partition=cpu".to_string()) && o.contains(&"--signal=B:USR1@120".to_string()),
        "{o:?}"
    );
}
