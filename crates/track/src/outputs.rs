//! The three files of a tracking run: `tracker.txt`, `map.json`, `map.ply`.

use crate::io::write_atomic;
use crate::map::ObjectMap;
use crate::mot_rows::{MotRow, to_mot_text};
use crate::ply::{ColouredPoint, PlyOptions, write_map_ply};
use std::path::{Path, PathBuf};

/// Paths written by [`write_outputs`].
#[derive(Debug, Clone, PartialEq)]
pub struct OutputPaths {
    pub tracker_txt: PathBuf,
    pub map_json: PathBuf,
    pub map_ply: PathBuf,
}

/// Writes `dir/tracker.txt` (MOTChallenge rows), `dir/map.json` and `dir/map.ply`,
/// each atomically, creating `dir` if needed.
pub fn write_outputs(
    dir: &Path,
    rows: &[MotRow],
    map: &ObjectMap,
    cloud: &[ColouredPoint],
    ply: &PlyOptions,
) -> std::io::Result<OutputPaths> {
    std::fs::create_dir_all(dir)?;
    let paths = OutputPaths {
        tracker_txt: dir.join("tracker.txt"),
        map_json: dir.join("map.json"),
        map_ply: dir.join("map.ply"),
    };
    write_atomic(&paths.tracker_txt, to_mot_text(rows).as_bytes())?;
    map.write_json(&paths.map_json)?;
    write_map_ply(&paths.map_ply, map, cloud, ply)?;
    Ok(paths)
}
