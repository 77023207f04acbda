//! The three files of a tracking run: `tracker.txt`, `map.json`, `map.ply`.

use crate::io::replace_set;
use crate::map::ObjectMap;
use crate::mot_rows::{MotRow, to_mot_text};
use crate::ply::{ColouredPoint, PlyOptions, map_to_ply_io};
use std::path::{Path, PathBuf};

/// The file names [`write_outputs`] writes into its folder.
pub const OUTPUT_FILES: [&str; 3] = ["tracker.txt", "map.json", "map.ply"];

/// Paths written by [`write_outputs`].
#[derive(Debug, Clone, PartialEq)]
pub struct OutputPaths {
    pub tracker_txt: PathBuf,
    pub map_json: PathBuf,
    pub map_ply: PathBuf,
}

/// Writes `dir/tracker.txt` (MOTChallenge rows), `dir/map.json` and `dir/map.ply`,
/// creating `dir` if needed, as one set (see [`write_outputs_with`]).
pub fn write_outputs(
    dir: &Path,
    rows: &[MotRow],
    map: &ObjectMap,
    cloud: &[ColouredPoint],
    ply: &PlyOptions,
) -> std::io::Result<OutputPaths> {
    write_outputs_with(dir, rows, map, cloud, ply, &[], &[])
}

/// [`write_outputs`] plus `extra` files (name, bytes) in the same folder, and without the
/// files named `stale` (an earlier set's files this one does not have). Every file is
/// written to its `.tmp` first, then the stale ones are removed and the renames come last
/// ([`replace_set`]), so a run killed while writing leaves the previous files complete,
/// never new ones beside half-written or stale ones.
pub fn write_outputs_with(
    dir: &Path,
    rows: &[MotRow],
    map: &ObjectMap,
    cloud: &[ColouredPoint],
    ply: &PlyOptions,
    extra: &[(&str, &[u8])],
    stale: &[&str],
) -> std::io::Result<OutputPaths> {
    // Before anything is written, the folder included: a map the PLY cannot hold leaves
    // the old set as it was.
    let ply_bytes = map_to_ply_io(map, cloud, ply)?;
    std::fs::create_dir_all(dir)?;
    let paths = OutputPaths {
        tracker_txt: dir.join(OUTPUT_FILES[0]),
        map_json: dir.join(OUTPUT_FILES[1]),
        map_ply: dir.join(OUTPUT_FILES[2]),
    };
    let text = to_mot_text(rows);
    let mut json = map.to_json();
    json.push('\n');
    let extra_paths: Vec<PathBuf> = extra.iter().map(|(name, _)| dir.join(name)).collect();
    let mut files: Vec<(&Path, &[u8])> = vec![
        (&paths.tracker_txt, text.as_bytes()),
        (&paths.map_json, json.as_bytes()),
        (&paths.map_ply, &ply_bytes),
    ];
    files.extend(
        extra_paths
            .iter()
            .zip(extra)
            .map(|(p, (_, b))| (p.as_path(), *b)),
    );
    let stale_paths: Vec<PathBuf> = stale.iter().map(|name| dir.join(name)).collect();
    let stale_refs: Vec<&Path> = stale_paths.iter().map(PathBuf::as_path).collect();
    replace_set(&files, &stale_refs)?;
    Ok(paths)
}
