//! Writes the small fake dataset the integration tests use (3 plants, 32 x 24 views) to a
//! folder, to try `cargo xtask sequences` or TrackEval on it without the renderer:
//! `cargo run --release -p motdetr-data --example demo_dataset -- DIR [N_PATH] [N_RANDOM]`.

#[path = "../tests/common/mod.rs"]
mod common;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(dir) = args.get(1) else {
        eprintln!("usage: demo_dataset DIR [N_PATH=120] [N_RANDOM=150]");
        std::process::exit(2);
    };
    let n_path = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(120);
    let n_random = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(150);
    let views = common::all_views(n_path, n_random, 0);
    let mut o = motdetr_data::WriterOptions::new("demo");
    o.pcd = None;
    common::write_dataset(std::path::Path::new(dir), &views, o);
    eprintln!("{} views written to {dir}", views.len());
}
