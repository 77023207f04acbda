//! Sequence building: pools, determinism, Real-Sort ordering, TrackEval layout.

mod common;

use motdetr_data::sequences::{
    SequenceOptions, build_sequences, pools, taken_outputs, write_sequences,
};
use motdetr_data::tour::{DistanceMatrix, best_nearest_neighbour_path, path_length};
use motdetr_data::{Dataset, Experiment, SequenceManifest, WriterOptions};
use std::path::Path;

fn dataset(dir: &Path) -> Dataset {
    let views = common::all_views(20, 15, 9);
    let mut o = WriterOptions::new("seqtest");
    o.pcd = None;
    common::write_dataset(dir, &views, o);
    Dataset::open(dir).unwrap()
}

fn read_tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = vec![];
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn pools_follow_the_experiments() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path());
    let real = pools(&ds, Experiment::RealSort);
    assert_eq!(
        real.keys().cloned().collect::<Vec<_>>(),
        ["p1_d40", "p1_d60", "p2_d40", "p2_d60"]
    );
    assert!(real.values().all(|v| v.len() == 20));
    assert_eq!(pools(&ds, Experiment::RealRandom), real);
    let syn = pools(&ds, Experiment::SyntheticRandom);
    assert_eq!(syn.keys().cloned().collect::<Vec<_>>(), ["p1", "p2"]);
    assert!(syn.values().all(|v| v.len() == 15));
    // Only test views.
    for v in real.values().chain(syn.values()) {
        for &i in v {
            assert_eq!(ds.split(i), motdetr_data::Split::Test);
        }
    }
}

#[test]
fn same_seed_same_files_and_different_seed_different_draws() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(&dir.path().join("ds"));
    for exp in Experiment::ALL {
        let opts = SequenceOptions {
            experiment: exp,
            reps: 3,
            len: 10,
            seed: 42,
        };
        let a = dir.path().join(format!("a-{exp}"));
        let b = dir.path().join(format!("b-{exp}"));
        let reps = build_sequences(&ds, &opts).unwrap();
        write_sequences(&ds, &reps, &opts, &a).unwrap();
        write_sequences(&ds, &build_sequences(&ds, &opts).unwrap(), &opts, &b).unwrap();
        let (ta, tb) = (read_tree(&a), read_tree(&b));
        assert_eq!(ta, tb);
        assert!(ta.iter().any(|(p, _)| p.ends_with("gt/gt.txt")));
        // Repetitions differ from each other, and another seed differs.
        assert_ne!(reps[0].sequences[0].views, reps[1].sequences[0].views);
        let other = build_sequences(&ds, &SequenceOptions { seed: 43, ..opts }).unwrap();
        assert_ne!(other[0].sequences[0].views, reps[0].sequences[0].views);
        for rep in &reps {
            for s in &rep.sequences {
                assert_eq!(s.views.len(), 10);
                let mut u = s.views.clone();
                u.sort();
                u.dedup();
                assert_eq!(u.len(), 10, "views drawn without replacement");
            }
        }
    }
}

#[test]
fn real_sort_orders_and_real_random_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path());
    let len = 15;
    let sort = build_sequences(
        &ds,
        &SequenceOptions {
            experiment: Experiment::RealSort,
            reps: 2,
            len,
            seed: 7,
        },
    )
    .unwrap();
    let random = build_sequences(
        &ds,
        &SequenceOptions {
            experiment: Experiment::RealRandom,
            reps: 2,
            len,
            seed: 7,
        },
    )
    .unwrap();
    let centres = |views: &[usize]| -> Vec<[f64; 3]> {
        views
            .iter()
            .map(|&i| {
                let c = ds.camera(i).unwrap().pose.centre();
                [c.x, c.y, c.z]
            })
            .collect()
    };
    for (rs, rr) in sort.iter().zip(&random) {
        for (s, r) in rs.sequences.iter().zip(&rr.sequences) {
            // Same draw, different order.
            let (mut a, mut b) = (s.views.clone(), r.views.clone());
            a.sort();
            b.sort();
            assert_eq!(a, b);
            let d_sort = DistanceMatrix::euclidean(&centres(&s.views));
            let d_rand = DistanceMatrix::euclidean(&centres(&r.views));
            let l_sort = path_length(&(0..len).collect::<Vec<_>>(), &d_sort);
            let l_rand = path_length(&(0..len).collect::<Vec<_>>(), &d_rand);
            assert!(l_sort < l_rand, "{l_sort} vs {l_rand}");
            // And no worse than the best nearest-neighbour path.
            let nn = best_nearest_neighbour_path(&d_sort);
            assert!(l_sort <= path_length(&nn, &d_sort) + 1e-12);
        }
    }
}

#[test]
fn trackeval_layout_and_gt_contents() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(&dir.path().join("ds"));
    let out = dir.path().join("seqs");
    let opts = SequenceOptions {
        experiment: Experiment::SyntheticRandom,
        reps: 5,
        len: 100,
        seed: 1,
    };
    let reps = build_sequences(&ds, &opts).unwrap();
    assert!(taken_outputs(&out, &reps, opts.experiment).is_empty());
    let benches = write_sequences(&ds, &reps, &opts, &out).unwrap();
    assert_eq!(benches.len(), 5);
    // Written once, every benchmark folder and the index would be replaced by a second run.
    let taken = taken_outputs(&out, &reps, opts.experiment);
    assert_eq!(taken.len(), 6, "{taken:?}");
    assert!(
        taken.contains(&"synthetic-random.json".to_string()),
        "{taken:?}"
    );
    let b1 = out.join("synthetic-random-r1");
    assert_eq!(
        std::fs::read_to_string(b1.join("seqmaps/synthetic-random-r1.txt")).unwrap(),
        "name\np1\np2\n"
    );
    let ini = std::fs::read_to_string(b1.join("gt/p1/seqinfo.ini")).unwrap();
    // The pool has 15 views: the sequence is shorter than requested.
    assert!(
        ini.contains("seqLength=15\n")
            && ini.contains("imWidth=32\n")
            && ini.contains("imHeight=24\n"),
        "{ini}"
    );
    let m = SequenceManifest::read(&b1.join("sequences.json")).unwrap();
    assert_eq!(m.sequences[0].length, 15);
    assert_eq!(m.requested_len, 100);
    // gt.txt rows match the annotations of the listed views, ids = track ids.
    let gt = std::fs::read_to_string(b1.join("gt/p1/gt/gt.txt")).unwrap();
    let rows: Vec<Vec<f64>> = gt
        .lines()
        .map(|l| l.split(',').map(|t| t.parse().unwrap()).collect())
        .collect();
    let mut expected = 0;
    for f in &m.sequences[0].frames {
        let i = ds.index_of(&f.view).unwrap();
        for a in ds.annotations(i) {
            expected += 1;
            assert!(rows.iter().any(|r| r[0] == f.frame as f64
                && r[1] == a.track_id as f64
                && r[2] == a.bbox[0]
                && r[5] == a.bbox[3]));
        }
    }
    assert_eq!(rows.len(), expected);
    assert!(
        rows.iter()
            .all(|r| r.len() == 9 && r[6] == 1.0 && r[7] == 1.0)
    );
    assert!(out.join("synthetic-random.json").exists());
}

#[test]
fn empty_experiment_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let views: Vec<_> = common::all_views(3, 0, 2)
        .into_iter()
        .filter(|v| v.plant == "p0")
        .collect();
    common::write_dataset(dir.path(), &views, WriterOptions::new("x"));
    let ds = Dataset::open(dir.path()).unwrap();
    let e = build_sequences(
        &ds,
        &SequenceOptions {
            experiment: Experiment::RealSort,
            reps: 1,
            len: 5,
            seed: 0,
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("no test views"), "{e}");
}

/// The paper draws each repetition's views afresh from a larger pool. At the recipe's test
/// size (300 robot-grid views per plant and distance, 500 random views per synthetic plant,
/// 100-view sequences) two repetitions share about a third (grid) or a fifth (random) of
/// their views: well under half, so the repetitions are not reorderings of one draw.
#[test]
fn repetitions_of_a_recipe_sized_pool_are_fresh_draws() {
    let dir = tempfile::tempdir().unwrap();
    let views = common::all_views(300, 500, 9);
    let mut o = WriterOptions::new("pooltest");
    o.pcd = None;
    common::write_dataset(dir.path(), &views, o);
    let ds = Dataset::open(dir.path()).unwrap();
    for (experiment, pool, expected) in [
        (Experiment::RealRandom, 300, 1.0 / 3.0),
        (Experiment::RealSort, 300, 1.0 / 3.0),
        (Experiment::SyntheticRandom, 500, 1.0 / 5.0),
    ] {
        assert!(pools(&ds, experiment).values().all(|v| v.len() == pool));
        let opts = SequenceOptions {
            experiment,
            reps: 5,
            len: 100,
            seed: 0,
        };
        let reps = build_sequences(&ds, &opts).unwrap();
        let (mut sum, mut n) = (0.0, 0);
        for a in 0..reps.len() {
            for b in a + 1..reps.len() {
                for (sa, sb) in reps[a].sequences.iter().zip(&reps[b].sequences) {
                    assert_eq!(sa.pool, sb.pool);
                    let shared = sa.views.iter().filter(|v| sb.views.contains(v)).count();
                    let fraction = shared as f64 / sa.views.len() as f64;
                    assert!(
                        fraction < 0.45,
                        "{experiment} {}: repetitions {} and {} share {shared} of 100 views",
                        sa.pool,
                        a + 1,
                        b + 1
                    );
                    sum += fraction;
                    n += 1;
                }
            }
        }
        let mean = sum / n as f64;
        assert!(
            (mean - expected).abs() < 0.05,
            "{experiment}: mean shared fraction {mean:.3}, expected about {expected:.3}"
        );
    }
}

/// A second run with another dataset into the same `out` replaces the benchmarks'
/// sequences whole: no sequence of the first dataset stays for `metrics` to score (it
/// lists the gt folders), the result reads as a fresh write, and what the program did not
/// write (a tracker folder, a note) stays. A folder it did not write is refused untouched.
#[test]
fn a_rerun_with_another_dataset_replaces_the_sequences_and_keeps_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let first = dataset(&dir.path().join("first"));
    let views: Vec<_> = common::all_views(20, 15, 9)
        .into_iter()
        .filter(|v| v.plant != "p1")
        .collect();
    let mut o = WriterOptions::new("second");
    o.pcd = None;
    common::write_dataset(&dir.path().join("second"), &views, o);
    let second = Dataset::open(dir.path().join("second")).unwrap();
    let opts = SequenceOptions {
        experiment: Experiment::SyntheticRandom,
        reps: 2,
        len: 5,
        seed: 3,
    };
    let out = dir.path().join("out");
    let reps = build_sequences(&first, &opts).unwrap();
    write_sequences(&first, &reps, &opts, &out).unwrap();
    let b1 = out.join("synthetic-random-r1");
    assert!(b1.join("gt/p1").is_dir() && b1.join("gt/p2").is_dir());
    let mine = b1.join("trackers/mine/data/p1.txt");
    std::fs::create_dir_all(mine.parent().unwrap()).unwrap();
    std::fs::write(&mine, b"1,1,0,0,1,1,1,-1,-1,-1\n").unwrap();
    std::fs::write(b1.join("notes.txt"), b"mine").unwrap();

    let reps2 = build_sequences(&second, &opts).unwrap();
    write_sequences(&second, &reps2, &opts, &out).unwrap();
    let names = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    for r in 1..=2 {
        assert_eq!(
            names(&out.join(format!("synthetic-random-r{r}/gt"))),
            ["p2"]
        );
    }
    assert_eq!(
        std::fs::read_to_string(b1.join("seqmaps/synthetic-random-r1.txt")).unwrap(),
        "name\np2\n"
    );
    assert_eq!(std::fs::read(&mine).unwrap(), b"1,1,0,0,1,1,1,-1,-1,-1\n");
    assert_eq!(std::fs::read(b1.join("notes.txt")).unwrap(), b"mine");
    // Apart from those, the folder is what a fresh write gives; no temporary folder stays.
    let fresh = dir.path().join("fresh");
    write_sequences(&second, &reps2, &opts, &fresh).unwrap();
    let ours = |d: &Path| -> Vec<(String, Vec<u8>)> {
        read_tree(d)
            .into_iter()
            .filter(|(p, _)| {
                !p.starts_with("synthetic-random-r1/trackers") && !p.ends_with("notes.txt")
            })
            .collect()
    };
    assert_eq!(ours(&out), ours(&fresh));
    assert_eq!(
        names(&out),
        [
            "synthetic-random-r1",
            "synthetic-random-r2",
            "synthetic-random.json"
        ]
    );
    assert_eq!(
        names(&b1),
        ["gt", "notes.txt", "seqmaps", "sequences.json", "trackers"]
    );

    // Not the program's: a benchmark folder without its sequences.json, a file in gt/ it
    // does not write, an index that is not one. Each is refused before anything is written.
    let before = read_tree(&out);
    let user = dir.path().join("user");
    std::fs::create_dir_all(user.join("synthetic-random-r1/gt/p2")).unwrap();
    std::fs::write(user.join("synthetic-random-r1/gt/p2/keep.txt"), b"mine").unwrap();
    let e = write_sequences(&first, &reps, &opts, &user)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("sequences.json") && e.contains("synthetic-random-r1"),
        "{e}"
    );
    assert_eq!(names(&user), ["synthetic-random-r1"]);
    std::fs::write(b1.join("gt/p2/gt/extra.txt"), b"mine").unwrap();
    let e = write_sequences(&first, &reps, &opts, &out)
        .unwrap_err()
        .to_string();
    assert!(e.contains("extra.txt"), "{e}");
    std::fs::remove_file(b1.join("gt/p2/gt/extra.txt")).unwrap();
    assert_eq!(read_tree(&out), before);
    let other = dir.path().join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("synthetic-random.json"), b"{\"mine\": 1}").unwrap();
    let e = write_sequences(&first, &reps, &opts, &other)
        .unwrap_err()
        .to_string();
    assert!(e.contains("synthetic-random.json"), "{e}");
    assert_eq!(names(&other), ["synthetic-random.json"]);
}
