//! Writes the README's example detections file (a few KB) to stdout:
//!
//! `cargo run --release -p motdetr-track --example sample_detections > assets/sample-detections.jsonl`
//!
//! Eight simulated tomatoes seen from twelve random viewpoints, ground-truth boxes,
//! 8-D embeddings (identity + noise) and 3D positions with 5 mm noise, seed 2024.

#[path = "../tests/sim/mod.rs"]
mod sim;

fn main() {
    let config = sim::SimConfig {
        tomatoes: 8,
        frames: 12,
        embedding_dim: 8,
        ..sim::SimConfig::default()
    };
    print!("{}", sim::to_jsonl(&sim::simulate(&config, 2024), 3));
}
