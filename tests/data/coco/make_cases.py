"""Extra COCO bbox reference cases for tests/oracle_coco.rs, computed with pycocotools.

Each case folder gets gt.json, detections.json and expected.json in the layout of
tests/data/oracle/detection/* (expected.json: `metrics` = the 12 summarize() numbers,
`AP_per_iou_threshold`, `AP_per_category_iou_50_95`, `coco_summarize_stdout`).

Run from anywhere (the venv is outside the repo and never a product dependency):

    python3 -m venv "$VENV"                 # VENV: any folder outside the repository
    "$VENV/bin/pip" install pycocotools==2.0.7 "numpy<2"
    "$VENV/bin/python" tests/data/coco/make_cases.py

Seeded: the same script gives the same files. Scores are distinct within each
case (no tie questions); boxes have 2 decimals.
"""

import contextlib
import io
import json
import os
import platform

import numpy as np
import pycocotools
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

HERE = os.path.dirname(os.path.abspath(__file__))
W, H = 960, 540
NAMES = ["AP", "AP50", "AP75", "AP_small", "AP_medium", "AP_large",
         "AR1", "AR10", "AR100", "AR_small", "AR_medium", "AR_large"]


def rand_box(rng, size_range):
    """A box with w*h roughly in size_range (pixels^2), inside the image."""
    area = rng.uniform(*size_range)
    aspect = rng.uniform(0.5, 2.0)
    w = min(W - 1, np.sqrt(area * aspect))
    h = min(H - 1, area / w)
    x = rng.uniform(0, W - w)
    y = rng.uniform(0, H - h)
    return [round(float(v), 2) for v in (x, y, w, h)]


def jitter(rng, box, amount):
    x, y, w, h = box
    return [round(float(v), 2) for v in (
        x + rng.normal(0, amount * w), y + rng.normal(0, amount * h),
        max(0.5, w * (1 + rng.normal(0, amount))), max(0.5, h * (1 + rng.normal(0, amount))))]


SIZES = {"small": (60, 900), "medium": (1800, 8000), "large": (10000, 40000)}


def make_case(name, seed, n_images, categories, crowd_rate, dets_per_gt, fp_per_image,
              sizes=("small", "medium", "large"), dense_image=None, gt_id_zero=False,
              area_scale=False):
    rng = np.random.default_rng(seed)
    # Non-contiguous, unsorted image ids: the evaluation sorts them.
    image_ids = [int(i) for i in rng.permutation(np.arange(100, 100 + 3 * n_images, 3))]
    images = [{"id": i, "width": W, "height": H, "file_name": f"img_{i:05d}.png"} for i in image_ids]
    gt_cats = [c for c in categories if c["id"] != 99]  # 99: listed, never annotated
    anns, dets = [], []
    ann_id = 0 if gt_id_zero else 1
    for img in image_ids:
        n_gt = int(rng.integers(0, 5))
        for _ in range(n_gt):
            cat = gt_cats[int(rng.integers(len(gt_cats)))]["id"]
            box = rand_box(rng, SIZES[sizes[int(rng.integers(len(sizes)))]])
            crowd = int(rng.random() < crowd_rate)
            area = box[2] * box[3]
            if crowd or area_scale:
                # COCO stores the segmentation's area, smaller than the box.
                area *= float(rng.uniform(0.6, 1.0))
            anns.append({"id": ann_id, "image_id": img, "category_id": cat, "bbox": box,
                         "area": round(area, 4), "iscrowd": crowd,
                         "seq": int(img % 7), "track_id": int(rng.integers(1, 50))})
            ann_id += 1
            # Detections near the GT: duplicates, sloppy ones, some missed.
            for _ in range(int(rng.poisson(dets_per_gt))):
                if crowd:
                    x, y, w, h = box
                    sub = [x + rng.uniform(0, w / 2), y + rng.uniform(0, h / 2), w / 3, h / 3]
                    d = [round(float(v), 2) for v in sub]
                else:
                    d = jitter(rng, box, float(rng.choice([0.02, 0.08, 0.2])))
                # Sometimes the wrong class.
                dc = cat if rng.random() < 0.9 else categories[int(rng.integers(len(categories)))]["id"]
                dets.append({"image_id": img, "category_id": dc, "bbox": d})
        for _ in range(int(rng.poisson(fp_per_image))):
            cat = categories[int(rng.integers(len(categories)))]["id"]
            dets.append({"image_id": img, "category_id": cat,
                         "bbox": rand_box(rng, SIZES[sizes[int(rng.integers(len(sizes)))]])})
    if dense_image is not None:
        # One image with more than 100 detections of one category: exercises maxDets.
        img = image_ids[0]
        cat = gt_cats[0]["id"]
        for _ in range(25):
            box = rand_box(rng, SIZES["medium"])
            anns.append({"id": ann_id, "image_id": img, "category_id": cat, "bbox": box,
                         "area": round(box[2] * box[3], 4), "iscrowd": 0})
            ann_id += 1
            for _ in range(int(rng.integers(2, 4))):
                dets.append({"image_id": img, "category_id": cat, "bbox": jitter(rng, box, 0.05)})
        for _ in range(dense_image):
            dets.append({"image_id": img, "category_id": cat, "bbox": rand_box(rng, SIZES["small"])})
    # Distinct scores, in random order relative to quality.
    scores = rng.permutation(np.linspace(0.001, 0.999, len(dets)))
    for d, s in zip(dets, scores):
        d["score"] = round(float(s), 6)
    assert len({d["score"] for d in dets}) == len(dets)
    rng.shuffle(dets)
    gt = {"info": {"description": name}, "images": images, "annotations": anns,
          "categories": categories}
    return gt, dets


def evaluate(case_dir):
    gt_path = os.path.join(case_dir, "gt.json")
    dt_path = os.path.join(case_dir, "detections.json")
    with contextlib.redirect_stdout(io.StringIO()):
        coco_gt = COCO(gt_path)
        coco_dt = coco_gt.loadRes(dt_path)
        ev = COCOeval(coco_gt, coco_dt, iouType="bbox")
        ev.evaluate()
        ev.accumulate()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        ev.summarize()
    prec = ev.eval["precision"]

    def mean_valid(p):
        p = p[p > -1]
        return float(np.mean(p)) if p.size else -1.0

    return {
        "metrics": {n: float(v) for n, v in zip(NAMES, ev.stats)},
        "AP_per_iou_threshold": {
            "iou": [float(t) for t in ev.params.iouThrs],
            "AP": [mean_valid(prec[t, :, :, 0, -1]) for t in range(len(ev.params.iouThrs))],
        },
        "AP_per_category_iou_50_95": {
            str(c): mean_valid(prec[:, :, k, 0, -1]) for k, c in enumerate(ev.params.catIds)
        },
        "coco_summarize_stdout": out.getvalue().rstrip("\n"),
    }


def write_json(path, obj, indent=None):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=indent, separators=(",", ":") if indent is None else None)
        f.write("\n")
    os.replace(tmp, path)


CATS3 = [{"id": 1, "name": "tomato"}, {"id": 2, "name": "peduncle"}, {"id": 7, "name": "leaf"}]
CASES = {
    # Crowd regions (ignored, absorb several detections), 3 categories, a 4th
    # category listed without any GT (-1, left out of the means).
    "crowd_multi_category": dict(seed=1, n_images=18,
                                 categories=CATS3 + [{"id": 99, "name": "never"}],
                                 crowd_rate=0.25, dets_per_gt=1.6, fp_per_image=1.2),
    # Many images, 2 categories, one image with > 100 detections (maxDets 1/10/100 differ).
    "many_images_maxdets": dict(seed=2, n_images=40, categories=CATS3[:2], crowd_rate=0.05,
                                dets_per_gt=1.3, fp_per_image=0.8, dense_image=110),
    # No small ground truth: AP_small and AR_small are -1; areas differ from w*h.
    "no_small_area_field": dict(seed=3, n_images=16, categories=CATS3[:1], crowd_rate=0.1,
                                dets_per_gt=1.5, fp_per_image=1.0, sizes=("medium", "large"),
                                area_scale=True),
    # A ground truth with annotation id 0: pycocotools counts detections matched
    # to it as unmatched (dtMatches stores the GT id, 0 reads as "no match").
    "gt_id_zero": dict(seed=4, n_images=6, categories=CATS3[:1], crowd_rate=0.0,
                       dets_per_gt=1.2, fp_per_image=0.5, gt_id_zero=True),
}


def main():
    for name, kw in CASES.items():
        case_dir = os.path.join(HERE, name)
        os.makedirs(case_dir, exist_ok=True)
        gt, dets = make_case(name, **kw)
        write_json(os.path.join(case_dir, "gt.json"), gt)
        write_json(os.path.join(case_dir, "detections.json"), dets)
        expected = {"case": name, **evaluate(case_dir), "provenance": {
            "python": platform.python_version(), "numpy": np.__version__,
            "pycocotools": getattr(pycocotools, "__version__", "2.0.7"),
            "script": "tests/data/coco/make_cases.py"}}
        write_json(os.path.join(case_dir, "expected.json"), expected, indent=1)
        m = expected["metrics"]
        print(f"{name}: {len(gt['annotations'])} GT, {len(dets)} dets, "
              f"AP={m['AP']:.4f} AP50={m['AP50']:.4f} AP_small={m['AP_small']:.4f} "
              f"AR1={m['AR1']:.4f} AR10={m['AR10']:.4f} AR100={m['AR100']:.4f}")


if __name__ == "__main__":
    main()
