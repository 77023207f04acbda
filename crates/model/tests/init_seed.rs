//! The initial network follows the seed alone (`MotDetrConfig::init` draws every weight at
//! once). Its own test binary: the backend RNG is global, and tests running beside it in the
//! same process would draw from it between the seed and the init.

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use motdetr_model::{MotDetr, MotDetrConfig, QuerySource};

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
    // In the same test, not a second one: tests of one binary run in parallel threads and
    // would draw from the global RNG between each other's seed and init.
    the_init_only_switches_leave_the_other_weights_of_a_seed_alone(&device);
}

fn the_init_only_switches_leave_the_other_weights_of_a_seed_alone(device: &Device) {
    // The token content of `SelectedWithContent` adds a module at the end of the field order
    // and box_size_init changes one bias after the draw: every weight drawn before stays
    // what it was without them.
    let cfg = MotDetrConfig::preset("tiny-2d")
        .unwrap()
        .with_num_ids(3)
        .with_queries(QuerySource::Selected);
    device.seed(7);
    let a = flat(&cfg.init(device));
    device.seed(7);
    let with = cfg
        .clone()
        .with_queries(QuerySource::SelectedWithContent)
        .with_box_size_init(Some(0.05));
    let b = flat(&with.init(device));
    assert!(b.len() > a.len());
    let differing = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    // Only the box head's (w, h) bias entries differ.
    assert_eq!(differing, 2, "{differing} weights differ");
}
