//! Memory is bounded by the input's size, not by the numbers in it: a huge value in any
//! numeric field of a PCD header, a PNG header or a dataset's JSON either is refused with an
//! error or costs no more than a small input does. A counting global allocator measures the
//! peak of each case; everything runs in one test so that no other test's allocations land in
//! a measurement.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use motdetr_data::{
    CameraFile, CocoFile, LayoutHint, RgbImage, pcd::parse_pcd, read_depth_png, read_rgb_png,
    write_rgb_png,
};
use motdetr_geometry::{CameraPose, Intrinsics};

struct Counting;
static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = CURRENT.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Peak bytes allocated while `f` runs, above what was allocated before it.
fn peak_of(f: impl FnOnce()) -> usize {
    let base = CURRENT.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    f();
    PEAK.load(Ordering::Relaxed) - base
}

/// A small file's whole budget: far below what any of the huge numbers would cost.
const LIMIT: usize = 4 << 20;

const HUGE: [&str; 4] = [
    "1000000000",
    "4294967295",
    "18446744073709551615",
    "99999999999999999999999999",
];

/// A 2 x 1 ASCII PCD with one field of its header replaced.
fn pcd_with(key: &str, value: &str, data: &str) -> String {
    let mut fields = vec![
        ("FIELDS", "x y z rgb".to_string()),
        ("SIZE", "4 4 4 4".to_string()),
        ("TYPE", "F F F F".to_string()),
        ("COUNT", "1 1 1 1".to_string()),
        ("WIDTH", "2".to_string()),
        ("HEIGHT", "1".to_string()),
        ("VIEWPOINT", "0 0 0 1 0 0 0".to_string()),
        ("POINTS", "2".to_string()),
        ("DATA", data.to_string()),
    ];
    for f in fields.iter_mut() {
        if f.0 == key {
            f.1 = value.to_string();
        }
    }
    let mut s: String = fields.iter().map(|(k, v)| format!("{k} {v}\n")).collect();
    if data == "ascii" {
        s.push_str("1 2 3 0\n4 5 6 0\n");
    }
    s
}

#[test]
fn huge_numbers_do_not_allocate_in_proportion() {
    let p = Path::new("cloud.pcd");
    let small = pcd_with("WIDTH", "2", "ascii");
    let bytes = peak_of(|| {
        parse_pcd(small.as_bytes(), p, LayoutHint::default()).expect("the small PCD parses");
    });
    assert!(bytes < LIMIT, "a two-point PCD took {bytes} bytes");

    // PCD header: every count, in every encoding; COUNT of the rgb field (x y z must be 1).
    // Encodings the reader does not know are refused before their points are allocated too
    // (found by fuzz/run.sh: `DATA` with no value, HEIGHT 7777777777710 and no POINTS).
    let found = "FIELDS x y z rgb\nSIZE 8 4 4 4\nTYPE F F F F\nWIDTH 2\nHEIGHT 7777777777710\nDATA";
    let bytes = peak_of(|| {
        assert!(parse_pcd(found.as_bytes(), p, LayoutHint::default()).is_err());
    });
    assert!(bytes < LIMIT, "the fuzz case: {bytes} bytes");
    for data in ["ascii", "binary", "binary_compressed", "lzf", ""] {
        for key in ["WIDTH", "HEIGHT", "POINTS"] {
            for huge in HUGE {
                let text = pcd_with(key, huge, data);
                let bytes = peak_of(|| {
                    let r = parse_pcd(text.as_bytes(), p, LayoutHint::default());
                    assert!(r.is_err(), "{data} {key} {huge} was accepted");
                });
                assert!(bytes < LIMIT, "{data} {key} = {huge}: {bytes} bytes");
            }
        }
        // WIDTH and POINTS agreeing, HEIGHT 1: the body is what must refuse it.
        for huge in HUGE {
            let text =
                pcd_with("WIDTH", huge, data).replace("POINTS 2\n", &format!("POINTS {huge}\n"));
            let bytes = peak_of(|| {
                let r = parse_pcd(text.as_bytes(), p, LayoutHint::default());
                assert!(r.is_err(), "{data} WIDTH = POINTS = {huge} was accepted");
            });
            assert!(
                bytes < LIMIT,
                "{data} WIDTH = POINTS = {huge}: {bytes} bytes"
            );
        }
        for count in ["1000000000", "9223372036854775807", "18446744073709551615"] {
            let text = pcd_with("COUNT", &format!("1 1 1 {count}"), data);
            let bytes = peak_of(|| {
                let _ = parse_pcd(text.as_bytes(), p, LayoutHint::default());
            });
            assert!(bytes < LIMIT, "{data} COUNT {count}: {bytes} bytes");
        }
    }
    // binary_compressed: the 8-byte size header of the body claims 4 GB uncompressed.
    for (csize, usize_) in [(4u32, u32::MAX), (u32::MAX, u32::MAX), (4, 1_000_000_000)] {
        let mut bytes = pcd_with("WIDTH", "2", "binary_compressed").into_bytes();
        bytes.extend_from_slice(&csize.to_le_bytes());
        bytes.extend_from_slice(&usize_.to_le_bytes());
        bytes.extend_from_slice(&[0, 1, 2, 3]);
        let peak = peak_of(|| {
            let r = parse_pcd(&bytes, p, LayoutHint::default());
            assert!(
                r.is_err(),
                "compressed sizes {csize} / {usize_} were accepted"
            );
        });
        assert!(
            peak < LIMIT,
            "compressed sizes {csize} / {usize_}: {peak} bytes"
        );
    }

    // PNG header: a valid 2 x 2 PNG whose IHDR claims a huge width and height.
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("rgb.png");
    let img = RgbImage {
        width: 2,
        height: 2,
        data: vec![7; 12],
    };
    write_rgb_png(&png, &img).unwrap();
    let good = std::fs::read(&png).unwrap();
    for (w, h) in [
        (16384u32, 16384u32),
        (1 << 20, 1 << 20),
        (u32::MAX, 1),
        (60000, 60000),
    ] {
        let mut b = good.clone();
        // Signature (8), IHDR length (4), "IHDR" (4), width (4), height (4), 5 more bytes, CRC.
        b[16..20].copy_from_slice(&w.to_be_bytes());
        b[20..24].copy_from_slice(&h.to_be_bytes());
        let crc = crc32fast::hash(&b[12..29]);
        b[29..33].copy_from_slice(&crc.to_be_bytes());
        let bad = dir.path().join("huge.png");
        std::fs::write(&bad, &b).unwrap();
        let peak = peak_of(|| {
            assert!(read_rgb_png(&bad).is_err(), "{w} x {h} PNG was accepted");
            assert!(
                read_depth_png(&bad).is_err(),
                "{w} x {h} depth PNG was accepted"
            );
        });
        assert!(peak < LIMIT, "PNG {w} x {h}: {peak} bytes");
    }
    let peak = peak_of(|| assert_eq!(read_rgb_png(&png).unwrap(), img));
    assert!(peak < LIMIT, "the 2 x 2 PNG took {peak} bytes");

    // COCO annotations and camera files: numbers are values, never sizes.
    let coco = dir.path().join("annotations.json");
    let camera = dir.path().join("camera.json");
    let intrinsics = Intrinsics::new(500.0, 500.0, 240.0, 135.0, 480, 270).unwrap();
    CameraFile::new(intrinsics, CameraPose::identity())
        .write(&camera)
        .unwrap();
    let camera_json = std::fs::read_to_string(&camera).unwrap();
    assert!(CameraFile::read(&camera).is_ok());
    for huge in HUGE.iter().chain(&["1e300", "-1e300"]) {
        let text = format!(
            r#"{{"images": [{{"id": {huge}, "file_name": "a.png", "width": {huge}, "height": {huge}}}],
               "annotations": [{{"id": {huge}, "image_id": {huge}, "category_id": 1,
                 "bbox": [0, 0, {huge}, {huge}], "area": {huge}, "iscrowd": 0,
                 "seq": {huge}, "track_id": {huge}}}],
               "categories": [{{"id": 1, "name": "tomato"}}]}}"#
        );
        std::fs::write(&coco, &text).unwrap();
        let peak = peak_of(|| {
            let _ = CocoFile::read(&coco);
        });
        assert!(peak < LIMIT, "COCO with {huge}: {peak} bytes");
        let text = camera_json
            .replace("\"width\": 480", &format!("\"width\": {huge}"))
            .replace("\"height\": 270", &format!("\"height\": {huge}"));
        assert_ne!(text, camera_json, "the camera file's layout changed");
        std::fs::write(&camera, &text).unwrap();
        let peak = peak_of(|| {
            let _ = CameraFile::read(&camera);
        });
        assert!(peak < LIMIT, "camera file with {huge}: {peak} bytes");
    }
}
