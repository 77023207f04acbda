//! `cargo xtask params --preset P [--json]`: parameter counts of a preset, split as in the
//! paper's table ("CNN" = the backbones, "transformer" = everything else, including the
//! 1x1 projections, queries, heads and the ID classifier), in PyTorch's convention (frozen
//! batch-norm running statistics are buffers, not parameters).

use anyhow::Context;
use motdetr_model::{MotDetrConfig, ParamCounts};

#[derive(clap::Args)]
pub struct Args {
    /// Preset: paper-3d, paper-2d, tiny-3d or tiny-2d.
    #[arg(long)]
    preset: String,
    /// Training identities, the size of the ID classifier (the paper's count assumes 1000).
    #[arg(long, default_value_t = 1000)]
    num_ids: usize,
    /// Encoder and decoder layers (presets: 6 for paper-*, following the code and the
    /// paper's table; the paper's text says 3).
    #[arg(long)]
    layers: Option<usize>,
    /// Print `{"cnn": n, "transformer": n, "total": n}`.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut cfg = MotDetrConfig::preset(&args.preset)?.with_num_ids(args.num_ids);
    if let Some(l) = args.layers {
        cfg.layers = l;
    }
    cfg.validate().context("preset with the given overrides")?;
    // Parameters are created lazily by Burn: counting allocates no weights.
    let model = cfg.init(&motdetr_model::Backend::Flex.device()?);
    let c = ParamCounts::of(&model);
    if args.json {
        println!("{}", serde_json::to_string(&c)?);
    } else {
        let m = |n: usize| n as f64 / 1e6;
        println!(
            "preset {} ({} layers, {} identities)",
            args.preset, cfg.layers, cfg.num_ids
        );
        println!("cnn          {:>12}  ({:.2} M)", c.cnn, m(c.cnn));
        println!(
            "transformer  {:>12}  ({:.2} M)",
            c.transformer,
            m(c.transformer)
        );
        println!("total        {:>12}  ({:.2} M)", c.total, m(c.total));
    }
    Ok(())
}
