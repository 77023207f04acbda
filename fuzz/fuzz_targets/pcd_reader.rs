//! PCD files from arbitrary bytes: `parse_pcd` never panics; an accepted cloud has
//! WIDTH x HEIGHT points and, with colour, three bytes per point. Memory is checked by
//! the runner's `-malloc_limit_mb` (fuzz/run.sh): a header number must not allocate in
//! proportion to itself.
#![no_main]

use libfuzzer_sys::fuzz_target;
use motdetr_data::{LayoutHint, pcd::parse_pcd};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(c) = parse_pcd(data, Path::new("fuzz.pcd"), LayoutHint::default()) else {
        return;
    };
    assert_eq!(c.cloud.points().len(), c.cloud.width() * c.cloud.height());
    if let Some(rgb) = &c.rgb {
        assert_eq!(rgb.data.len(), 3 * c.cloud.points().len());
    }
});
