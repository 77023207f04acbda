//! FairMOT's parameter counts in PyTorch's convention ([`crate::params::pytorch_param_count`]:
//! frozen batch norm's running statistics are buffers, not parameters).

use serde::Serialize;

use super::FairMot;
use crate::params::pytorch_param_count;

/// Counts by part. `network` is what runs at inference (backbone + neck + heads);
/// `training_only` the ID classifier and the two task weights, which FairMOT keeps in its
/// loss module and its checkpoints do not count as the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct FairMotParamCounts {
    pub backbone: usize,
    pub neck: usize,
    pub heads: usize,
    pub network: usize,
    pub training_only: usize,
    pub total: usize,
}

impl FairMotParamCounts {
    pub fn of(model: &FairMot) -> Self {
        let backbone = pytorch_param_count(&model.backbone);
        let neck = pytorch_param_count(&model.neck);
        let heads = pytorch_param_count(&model.heads);
        let training_only =
            pytorch_param_count(&model.id_classifier) + pytorch_param_count(&model.uncertainty);
        let network = backbone + neck + heads;
        Self {
            backbone,
            neck,
            heads,
            network,
            training_only,
            total: network + training_only,
        }
    }
}

impl super::FairMotConfig {
    /// The counts of this configuration's network, without allocating its weights.
    pub fn param_counts(&self) -> FairMotParamCounts {
        FairMotParamCounts::of(&self.init_lazy(&burn::prelude::Device::flex()))
    }
}

#[cfg(test)]
mod tests {
    use super::super::FairMotConfig;
    use super::*;
    use burn::prelude::*;

    /// fairmot-34 by hand (3x3 convolutions with bias, 4x4 transposed convolutions with
    /// bias):
    /// * backbone: torchvision ResNet34 without fc, 21_284_672;
    /// * neck stage 1 (512 -> 256, skip 256): 1_179_904 + 1_048_832 + 590_080 + 590_080;
    ///   stage 2 (256 -> 128, skip 128): 295_040 + 262_272 + 147_584 + 147_584;
    ///   stage 3 (128 -> 64, skip 64): 73_792 + 65_600 + 36_928 + 36_928; 4_474_624 in all;
    /// * heads: 4 x (64 * 256 * 9 + 256) + 257 + 1_028 + 514 + 32_896 = 625_543;
    /// * ID classifier for 1000 identities 129_000, task weights 2.
    ///
    /// FairMOT's own network has 438,835 more: each of its nine deformable convolutions
    /// has an offset convolution (`27 * 9 * C_in + 27`, 435,699 for `C_in` summing to 1,792),
    /// its twelve neck batch norms 3,584 affine parameters, and its transposed convolutions
    /// no bias (-448).
    #[test]
    fn fairmot_34_by_hand() {
        let device = Device::flex();
        // Burn's parameters are lazy: counting does not allocate the weights.
        let cfg = FairMotConfig::preset("fairmot-34").unwrap();
        let c = FairMotParamCounts::of(&cfg.init_lazy(&device));
        assert_eq!(cfg.param_counts(), c);
        eprintln!("fairmot-34: {c:?}");
        assert_eq!(
            c,
            FairMotParamCounts {
                backbone: 21_284_672,
                neck: 4_474_624,
                heads: 625_543,
                network: 26_384_839,
                training_only: 129_002,
                total: 26_513_841,
            }
        );
        let tiny = FairMotConfig::preset("fairmot-tiny")
            .unwrap()
            .param_counts();
        eprintln!("fairmot-tiny: {tiny:?}");
    }
}
