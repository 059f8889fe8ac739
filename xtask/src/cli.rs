//! What the commands share: the progress bars (the library's [`Observer`]),
//! the flags of a training run and of the anchors, trajectory files, and the
//! parsing of `--split` and `--device`.

mod run_args;
mod trajectory_file;

use std::sync::Mutex;

use anyhow::{Result, bail};
use forefly_metrics::Split;
use forefly_model::DeviceChoice;
use forefly_train::{Devices, Observer};
use indicatif::{ProgressBar, ProgressStyle};

pub(crate) use run_args::RunArgs;
pub(crate) use trajectory_file::{AnchorArgs, read_positions};

/// Smallest and largest side of a picture (`plot --size`, `render
/// --map-size`), pixels: the largest is a 192 MiB RGB buffer.
pub(crate) const PICTURE_SIDE: std::ops::RangeInclusive<u32> = 64..=8192;

/// Refuses a picture side outside [`PICTURE_SIDE`] given by `flag`.
pub(crate) fn check_picture_side(flag: &str, side: u32) -> Result<()> {
    if !PICTURE_SIDE.contains(&side) {
        bail!(
            "{flag} {side} is out of range: a picture side is {} to {} pixels",
            PICTURE_SIDE.start(),
            PICTURE_SIDE.end()
        );
    }
    Ok(())
}

/// A progress bar of `len` steps titled `what`.
pub(crate) fn progress(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(what.to_owned());
    bar
}

/// The library's progress on stderr: one indicatif bar per task, notes as
/// lines.
#[derive(Default)]
pub(crate) struct Bars {
    bar: Mutex<Option<ProgressBar>>,
}

impl Bars {
    fn with(&self, f: impl FnOnce(&mut Option<ProgressBar>)) {
        // A poisoned lock only means another thread panicked mid-update; the
        // bar itself is still usable.
        let mut guard = self.bar.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut guard);
    }
}

impl Observer for Bars {
    fn task(&self, name: &str, len: usize, done: usize) {
        self.with(|b| {
            if let Some(old) = b.take() {
                old.finish_and_clear();
            }
            let bar = progress(len, name);
            bar.set_position(done as u64);
            *b = Some(bar);
        });
    }
    fn advance(&self, status: Option<&str>) {
        self.with(|b| {
            if let Some(bar) = b {
                bar.inc(1);
                if let Some(s) = status {
                    bar.set_message(s.to_owned());
                }
            }
        });
    }
    fn task_done(&self) {
        self.with(|b| {
            if let Some(bar) = b.take() {
                bar.finish_and_clear();
            }
        });
    }
    fn note(&self, line: &str) {
        self.with(|b| match b {
            Some(bar) => bar.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        });
    }
    fn stop_requested(&self) -> bool {
        crate::signals::stop_requested()
    }
}

/// The splits named by `--split`: one split, or `all`.
pub(crate) fn parse_splits(name: &str) -> Result<Vec<Split>> {
    if name == "all" {
        return Ok(Split::ALL.to_vec());
    }
    match Split::from_name(name) {
        Some(s) => Ok(vec![s]),
        None => bail!("unknown split {name:?}: expected seen, unseen_map, unseen_object or all"),
    }
}

/// The devices `--device` names (flex, ndarray or wgpu).
pub(crate) fn devices(name: &str) -> Result<Devices> {
    let choice: DeviceChoice = name.parse()?;
    Ok(Devices::new(choice)?)
}

/// `mean ± std` (sample standard deviation; `–` without values).
pub(crate) fn mean_std(v: &[f64]) -> String {
    if v.is_empty() {
        return "–".into();
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    format!("{mean:.2} ± {:.2}", var.sqrt())
}

/// CPU seconds this process has used (user + system), from
/// `/proc/self/stat` (clock ticks of 1/100 s, Linux's fixed `USER_HZ`);
/// `None` elsewhere.
pub(crate) fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are
    // the 14th and 15th fields of the line.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    Some(ticks as f64 / 100.0)
}
