//! PCD interoperability check with other readers (see `tools/open3d_check.py`).
//!
//! `cargo run --release -p motdetr-data --example pcd_interop -- write DIR` writes
//! `DIR/{binary,ascii}.pcd` (a 6 x 4 organised cloud with holes and colours) and
//! `DIR/expected.json` (the points in file order, NaN as null, and colours).
//! `... -- read FILE` reads any PCD and prints its size, valid points, first valid point,
//! its colour and the viewpoint, as JSON.

use motdetr_data::RgbImage;
use motdetr_data::pcd::{LayoutHint, PcdEncoding, PcdLayout, read_pcd, write_pcd};
use motdetr_geometry::OrganisedCloud;
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("write") => {
            let dir = Path::new(&args[2]);
            std::fs::create_dir_all(dir).unwrap();
            let (w, h) = (6usize, 4usize);
            let pts: Vec<[f32; 3]> = (0..w * h)
                .map(|i| {
                    if i % 5 == 3 {
                        [f32::NAN; 3]
                    } else {
                        [0.01 * i as f32, -0.02 * i as f32, 0.5 + 0.001 * i as f32]
                    }
                })
                .collect();
            let cols: Vec<u8> = (0..w * h)
                .flat_map(|i| [(40 * i % 256) as u8, (255 - 9 * i) as u8, (i * 3) as u8])
                .collect();
            let cloud = OrganisedCloud::new(w, h, pts.clone()).unwrap();
            let rgb = RgbImage::new(w as u32, h as u32, cols.clone()).unwrap();
            let vp = [0.1, 0.2, 0.3, 0.5f64.sqrt(), 0.5f64.sqrt(), 0.0, 0.0];
            for (name, enc) in [
                ("binary", PcdEncoding::Binary),
                ("ascii", PcdEncoding::Ascii),
            ] {
                write_pcd(
                    &dir.join(format!("{name}.pcd")),
                    &cloud,
                    Some(&rgb),
                    vp,
                    enc,
                    PcdLayout::Standard,
                )
                .unwrap();
            }
            let expected = serde_json::json!({
                "width": w, "height": h, "viewpoint": vp,
                "points": pts.iter().map(|p| if p[0].is_nan() { serde_json::Value::Null } else { serde_json::json!(p) }).collect::<Vec<_>>(),
                "colors": cols.chunks(3).collect::<Vec<_>>(),
            });
            std::fs::write(
                dir.join("expected.json"),
                serde_json::to_string_pretty(&expected).unwrap(),
            )
            .unwrap();
        }
        Some("read") => {
            let c = read_pcd(Path::new(&args[2]), LayoutHint::default()).unwrap_or_else(|e| {
                eprintln!("error: {e}");
                std::process::exit(2)
            });
            let pts = c.cloud.points();
            let first = pts.iter().position(|p| p.iter().all(|v| v.is_finite()));
            let out = serde_json::json!({
                "width": c.cloud.width(), "height": c.cloud.height(), "valid": c.cloud.num_valid(),
                "first_valid_index": first, "first_valid": first.map(|i| pts[i]),
                "first_valid_rgb": first.and_then(|i| c.rgb.as_ref().map(|r| r.pixel((i % r.width as usize) as u32, (i / r.width as usize) as u32))),
                "viewpoint": c.viewpoint,
                "points": pts.iter().map(|p| if p[0].is_nan() { serde_json::Value::Null } else { serde_json::json!(p) }).collect::<Vec<_>>(),
                "colors": c.rgb.as_ref().map(|r| r.data.chunks(3).map(|x| x.to_vec()).collect::<Vec<_>>()),
            });
            println!("{}", serde_json::to_string(&out).unwrap());
        }
        _ => {
            eprintln!("usage: pcd_interop write DIR | read FILE");
            std::process::exit(2);
        }
    }
}
