//! A dataset folder of either layout this crate reads, detected from what is
//! in it, as an index of episodes read one at a time (a dataset larger than
//! memory is never loaded whole):
//!
//! | layout | recognised by | episode |
//! |---|---|---|
//! | [`DatasetLayout::Episodes`] (`cargo xtask gen-data`) | `DIR/manifest.json` | `DIR/episodes/<id>/` ([`read_episode`]) |
//! | [`DatasetLayout::TravelUav`] | `DIR/<scene>/<trajectory>/merged_data.json`, or `DIR/<trajectory>/...` (`DIR` is one scene), or `DIR/merged_data.json` (one trajectory) | [`read_traveluav`] |
//!
//! TravelUAV trajectories are named `<scene>-<trajectory>` (trajectory
//! folder names repeat across scenes) and take their split from the scene:
//! TravelUAV's unseen maps ([`TRAVELUAV_UNSEEN_MAPS`]) are `unseen_map`,
//! every other scene `seen` (its unseen-object split lists trajectories in
//! files outside this layout).

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use forefly_metrics::Split;

use crate::episode::{EpisodeData, read_episode, read_manifest};
use crate::error::{DataError, Result, io};
use crate::traveluav::read_traveluav;

/// The scenes TravelUAV holds out as unseen maps.
pub const TRAVELUAV_UNSEEN_MAPS: [&str; 2] = ["Carla_Town03", "ModularPark"];

/// How a dataset folder is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DatasetLayout {
    /// This workspace's format: `manifest.json` and `episodes/<id>/`.
    Episodes,
    /// TravelUAV's per-trajectory folders.
    TravelUav,
}

impl DatasetLayout {
    /// `episodes` or `traveluav`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Episodes => "episodes",
            Self::TravelUav => "traveluav",
        }
    }
}

impl std::fmt::Display for DatasetLayout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One episode of a [`Dataset`].
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetEntry {
    /// Unique id within the dataset.
    pub id: String,
    /// Its folder.
    pub dir: PathBuf,
    /// The scene (TravelUAV) it was recorded in; `None` for [`DatasetLayout::Episodes`].
    pub scene: Option<String>,
}

/// The episodes of a dataset folder, in order (manifest order, or sorted
/// scene and trajectory names).
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    root: PathBuf,
    layout: DatasetLayout,
    entries: Vec<DatasetEntry>,
}

fn layout_error(path: &Path, reason: impl Into<String>) -> DataError {
    DataError::Layout {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn subfolders(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io(dir))? {
        let p = e.map_err(io(dir))?.path();
        if p.is_dir() {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

fn name_of(p: &Path) -> String {
    p.file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("")
        .to_owned()
}

impl Dataset {
    /// Detects the layout of `dir` and lists its episodes (reading only the
    /// manifest or the folder names). An empty dataset, a folder of neither
    /// layout, or two episodes with one id is an error naming the folder.
    pub fn open(dir: &Path) -> Result<Self> {
        if !dir.exists() {
            return Err(DataError::Missing {
                path: dir.to_path_buf(),
            });
        }
        if !dir.is_dir() {
            return Err(layout_error(dir, "not a folder"));
        }
        let (layout, entries) = if dir.join("manifest.json").is_file() {
            let m = read_manifest(dir)?;
            let entries = m
                .episodes
                .into_iter()
                .map(|id| DatasetEntry {
                    dir: dir.join("episodes").join(&id),
                    id,
                    scene: None,
                })
                .collect();
            (DatasetLayout::Episodes, entries)
        } else {
            (DatasetLayout::TravelUav, Self::trajectories(dir)?)
        };
        if entries.is_empty() {
            return Err(layout_error(
                dir,
                match layout {
                    DatasetLayout::Episodes => "manifest.json lists no episode",
                    DatasetLayout::TravelUav => {
                        "neither a gen-data dataset (manifest.json) nor a TravelUAV folder \
                         (<scene>/<trajectory>/merged_data.json)"
                    }
                },
            ));
        }
        let mut seen = HashSet::new();
        for e in &entries {
            if !seen.insert(e.id.as_str()) {
                return Err(layout_error(
                    dir,
                    format!("episode id {:?} occurs twice", e.id),
                ));
            }
        }
        Ok(Self {
            root: dir.to_path_buf(),
            layout,
            entries,
        })
    }

    /// TravelUAV trajectory folders under `dir`: itself, its children, or
    /// its grandchildren (the first level that holds any).
    fn trajectories(dir: &Path) -> Result<Vec<DatasetEntry>> {
        let is_traj = |p: &Path| p.join("merged_data.json").is_file();
        let entry = |traj: &Path, scene: String| DatasetEntry {
            id: format!("{scene}-{}", name_of(traj)),
            dir: traj.to_path_buf(),
            scene: Some(scene),
        };
        let parent_name = |p: &Path| {
            std::fs::canonicalize(p)
                .ok()
                .and_then(|c| c.parent().map(name_of))
                .unwrap_or_default()
        };
        if is_traj(dir) {
            return Ok(vec![entry(dir, parent_name(dir))]);
        }
        let children = subfolders(dir)?;
        let direct: Vec<&PathBuf> = children.iter().filter(|c| is_traj(c)).collect();
        if !direct.is_empty() {
            let scene = std::fs::canonicalize(dir)
                .map(|c| name_of(&c))
                .unwrap_or_else(|_| name_of(dir));
            return Ok(direct
                .into_iter()
                .map(|t| entry(t, scene.clone()))
                .collect());
        }
        let mut out = Vec::new();
        for scene in &children {
            for traj in subfolders(scene)? {
                if is_traj(&traj) {
                    out.push(entry(&traj, name_of(scene)));
                }
            }
        }
        Ok(out)
    }

    /// The folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Its layout.
    pub fn layout(&self) -> DatasetLayout {
        self.layout
    }

    /// Its episodes, in order.
    pub fn entries(&self) -> &[DatasetEntry] {
        &self.entries
    }

    /// Episodes.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether it has none (never, once opened).
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Whether the layout records depth and semantic labels (this
    /// workspace's episodes may; the TravelUAV reader reads RGB alone).
    pub fn may_record_labels(&self) -> bool {
        self.layout == DatasetLayout::Episodes
    }

    /// Reads episode `index` (frames and all), validated; its id is the
    /// entry's (an `episode.json` whose `id` differs from its folder's is
    /// an error).
    pub fn read(&self, index: usize) -> Result<EpisodeData> {
        let Some(e) = self.entries.get(index) else {
            return Err(layout_error(
                &self.root,
                format!("episode {index} of {}", self.entries.len()),
            ));
        };
        match self.layout {
            DatasetLayout::Episodes => {
                let ep = read_episode(&e.dir)?;
                if ep.meta.id != e.id {
                    return Err(DataError::Field {
                        path: e.dir.join("episode.json"),
                        field: "id".into(),
                        reason: format!(
                            "{:?}, but the manifest names this folder {:?}",
                            ep.meta.id, e.id
                        ),
                    });
                }
                Ok(ep)
            }
            DatasetLayout::TravelUav => {
                let scene = e.scene.as_deref().unwrap_or("");
                let split = if TRAVELUAV_UNSEEN_MAPS.contains(&scene) {
                    Split::UnseenMap
                } else {
                    Split::Seen
                };
                let mut ep = read_traveluav(&e.dir, split)?;
                ep.meta.id.clone_from(&e.id);
                Ok(ep)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/traveluav-fixture")
    }

    #[test]
    fn the_traveluav_fixture_is_found_at_every_level() {
        let root = Dataset::open(&fixture()).expect("root");
        assert_eq!(root.layout(), DatasetLayout::TravelUav);
        assert_eq!(root.len(), 1);
        assert_eq!(root.entries()[0].id, "ModularPark-traj_0001");
        let ep = root.read(0).expect("read");
        assert_eq!(ep.meta.id, "ModularPark-traj_0001");
        // ModularPark is one of TravelUAV's unseen maps.
        assert_eq!(ep.split(), Split::UnseenMap);
        assert_eq!(ep.len(), 3);
        for dir in [
            fixture().join("ModularPark"),
            fixture().join("ModularPark/traj_0001"),
        ] {
            let d = Dataset::open(&dir).expect("scene or trajectory");
            assert_eq!(
                d.entries()[0].id,
                "ModularPark-traj_0001",
                "{}",
                dir.display()
            );
        }
        assert!(!root.may_record_labels());
        assert!(root.read(1).is_err());
    }

    #[test]
    fn neither_layout_missing_and_files_are_named() {
        let dir = std::env::temp_dir().join(format!("forefly-dataset-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("empty")).expect("dir");
        let e = Dataset::open(&dir).expect_err("nothing");
        assert!(matches!(e, DataError::Layout { .. }), "{e}");
        assert!(e.to_string().contains("TravelUAV"), "{e}");
        let e = Dataset::open(&dir.join("nope")).expect_err("missing");
        assert!(matches!(e, DataError::Missing { .. }), "{e}");
        std::fs::write(dir.join("f"), b"x").expect("file");
        let e = Dataset::open(&dir.join("f")).expect_err("file");
        assert!(e.to_string().contains("not a folder"), "{e}");
        crate::write_manifest(&dir.join("m"), &[]).expect("manifest");
        let e = Dataset::open(&dir.join("m")).expect_err("no episodes");
        assert!(e.to_string().contains("lists no episode"), "{e}");
        crate::write_manifest(&dir.join("m"), &["a".into(), "a".into()]).expect("manifest");
        let e = Dataset::open(&dir.join("m")).expect_err("twice");
        assert!(e.to_string().contains("occurs twice"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
