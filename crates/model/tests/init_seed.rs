//! The initial network follows the seed alone (`MotDetrConfig::init` draws every weight at
//! once). Its own test binary: the backend RNG is global, and tests running beside it in the
//! same process would draw from it between the seed and the init.

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use motdetr_model::{MotDetr, MotDetrConfig};

fn flat(m: &MotDetr) -> Vec<f32> {
    struct Flat(Vec<f32>);
    impl ModuleVisitor for Flat {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            self.0.extend(
                p.val()
                    .into_data()
                    .convert::<f32>()
                    .try_to_vec::<f32>()
                    .unwrap(),
            );
        }
    }
    let mut f = Flat(Vec::new());
    m.visit(&mut f);
    f.0
}

#[test]
fn initial_weights_follow_the_seed_not_the_first_forward() {
    let device = Device::flex();
    let cfg = MotDetrConfig::preset("tiny-2d").unwrap().with_num_ids(3);
    device.seed(7);
    let a = cfg.init(&device);
    // Reseeding and a forward pass after init must not change the weights (with Burn's lazy
    // initialisers they would be drawn here, from seed 8).
    device.seed(8);
    let _ = a.forward(Tensor::<4>::zeros([1, 3, 32, 32], &device), None);
    let a = flat(&a);
    device.seed(7);
    let b = flat(&cfg.init(&device));
    assert_eq!(a, b);
    device.seed(9);
    assert_ne!(a, flat(&cfg.init(&device)), "the seed changes the weights");
}
