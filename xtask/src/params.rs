//! `cargo xtask params --preset P [--json]` (or `--config DIR/config.json`, a trained
//! network's own): parameter counts of a network, split as in the
//! paper's table ("CNN" = the backbones, "transformer" = everything else, including the
//! 1x1 projections, queries, heads and the ID classifier), in PyTorch's convention (frozen
//! batch-norm running statistics are buffers, not parameters).

use motdetr_model::{MotDetrConfig, ParamCounts};

#[derive(clap::Args)]
pub struct Args {
    /// Preset: paper-3d, paper-2d, tiny-3d, tiny-2d, or FairMOT's fairmot-34 / fairmot-tiny
    /// (counted as backbone / neck / heads, the ID classifier apart).
    #[arg(long, required_unless_present = "config", conflicts_with = "config")]
    preset: Option<String>,
    /// A trained network's `config.json` (a checkpoint folder's), instead of a preset.
    #[arg(long, conflicts_with_all = ["num_ids", "layers"])]
    config: Option<std::path::PathBuf>,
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
    if let Some(preset) = args.preset.as_deref().filter(|p| p.starts_with("fairmot")) {
        return fairmot(preset, &args);
    }
    let (cfg, name) = match (&args.preset, &args.config) {
        (_, Some(path)) => (MotDetrConfig::load_json(path)?, path.display().to_string()),
        (Some(preset), None) => {
            let mut cfg = MotDetrConfig::preset(preset)?.with_num_ids(args.num_ids);
            if let Some(l) = args.layers {
                cfg.layers = l;
            }
            (cfg, format!("preset {preset}"))
        }
        (None, None) => anyhow::bail!("give --preset or --config"),
    };
    cfg.validate()
        .map_err(|e| flag_error(e, args.config.is_none()))?;
    // Parameters are created lazily by Burn: counting allocates no weights.
    let model = cfg.init(&motdetr_model::Backend::Flex.device()?);
    let c = ParamCounts::of(&model);
    if args.json {
        println!("{}", serde_json::to_string(&c)?);
    } else {
        let m = |n: usize| n as f64 / 1e6;
        println!("{name} ({} layers, {} identities)", cfg.layers, cfg.num_ids);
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

/// FairMOT's counts (`motdetr_model::fairmot`): the network that runs at inference and,
/// apart, the ID classifier and the two task weights that only training uses.
fn fairmot(preset: &str, args: &Args) -> anyhow::Result<()> {
    if args.layers.is_some() {
        anyhow::bail!("--layers: FairMOT has no transformer layers");
    }
    let mut cfg = motdetr_model::fairmot::FairMotConfig::preset(preset)?;
    cfg.num_ids = args.num_ids;
    // As training checks it: a network it would refuse (fewer than 3 identities) has no
    // counts to print.
    cfg.validate().map_err(|e| flag_error(e, true))?;
    let c = cfg.param_counts();
    if args.json {
        println!("{}", serde_json::to_string(&c)?);
        return Ok(());
    }
    let m = |n: usize| n as f64 / 1e6;
    println!("preset {preset} ({} identities)", cfg.num_ids);
    for (part, n) in [
        ("backbone", c.backbone),
        ("neck", c.neck),
        ("heads", c.heads),
        ("network", c.network),
        ("training only", c.training_only),
        ("total", c.total),
    ] {
        println!("{part:<14}{n:>12}  ({:.2} M)", m(n));
    }
    Ok(())
}

/// A network setting's refusal; with `flags` (a preset's settings come from the command
/// line) the fields `--layers` and `--num-ids` set are named as those flags.
fn flag_error(e: motdetr_model::ModelError, flags: bool) -> anyhow::Error {
    match e {
        motdetr_model::ModelError::Config { field, message }
            if flags && ["layers", "num_ids"].contains(&field) =>
        {
            anyhow::anyhow!("{} {message}", crate::field_flag(field))
        }
        e => anyhow::Error::new(e).context("the network's settings"),
    }
}
