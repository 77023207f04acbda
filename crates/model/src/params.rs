//! Parameter counts as PyTorch's `sum(p.numel() for p in model.parameters())` gives them.
//!
//! The one difference from Burn's `Module::num_params` is batch norm: PyTorch keeps
//! `running_mean` / `running_var` as buffers, not parameters, while the frozen batch norm
//! here stores them as (non-trainable) Burn parameters so that they are saved and loaded. A
//! path-aware visitor leaves them out; the frozen affine `weight` / `bias` are counted, as
//! PyTorch counts a `BatchNorm2d`'s (and as the paper's table does).

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use serde::Serialize;

use crate::motdetr::MotDetr;

struct CountWithoutRunningStats {
    path: Vec<String>,
    count: usize,
}

impl ModuleVisitor for CountWithoutRunningStats {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let is_buffer = matches!(
            self.path.last().map(String::as_str),
            Some("running_mean" | "running_var")
        );
        if !is_buffer {
            self.count += param.lazy_shape().num_elements();
        }
    }
}

/// PyTorch-convention parameter count of any module (no weights are materialised).
pub fn pytorch_param_count<M: Module>(module: &M) -> usize {
    let mut v = CountWithoutRunningStats {
        path: Vec::new(),
        count: 0,
    };
    module.visit(&mut v);
    v.count
}

/// The paper's split: "cnn" = the backbone(s), "transformer" = everything else (projections,
/// transformer, queries, heads including the ID classifier, and the two task weights).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ParamCounts {
    pub cnn: usize,
    pub transformer: usize,
    pub total: usize,
}

impl ParamCounts {
    pub fn of(model: &MotDetr) -> Self {
        let cnn: usize = model.backbones().map(pytorch_param_count).sum();
        let total = pytorch_param_count(model);
        Self {
            cnn,
            transformer: total - cnn,
            total,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MotDetrConfig;

    /// PyTorch's count of the reference network (burn-on-this-machine.md): CNN 42.57 M,
    /// rest 17.86 M (3D); 21.28 M / 17.86 M (2D); 1000 identities, 1 class, 30 queries.
    /// Exact figures derived by hand: ResNet34 without fc 21_284_672; transformer 6 + 6 at
    /// d 256 with final norms 17_363_968; projections 131_328; queries 7_680; heads
    /// 514 + 132_612 + 98_688 + 129_000; task weights 2.
    #[test]
    fn paper_presets_match_pytorch_counts() {
        let device = Device::flex();
        let rest = 17_363_968 + 131_328 + 7_680 + 514 + 132_612 + 98_688 + 129_000 + 2;
        let c3 = ParamCounts::of(&MotDetrConfig::preset("paper-3d").unwrap().init(&device));
        assert_eq!(
            c3,
            ParamCounts {
                cnn: 2 * 21_284_672,
                transformer: rest,
                total: 2 * 21_284_672 + rest
            }
        );
        let c2 = ParamCounts::of(&MotDetrConfig::preset("paper-2d").unwrap().init(&device));
        assert_eq!(
            c2,
            ParamCounts {
                cnn: 21_284_672,
                transformer: rest,
                total: 21_284_672 + rest
            }
        );
    }
}
