//! COCO JSON: a ground-truth file and a results list.
//!
//! Parsed through `serde_json::Value` and walked by hand rather than with
//! `#[derive(Deserialize)]`, so that each error names the exact field
//! (`annotations[12].bbox[3]`) and the file. Fields the evaluation does not use
//! (`file_name`, `segmentation`, the project's `seq` and `track_id`, ...) are
//! accepted and ignored.
//!
//! Required, as pycocotools reads them: `images[].id`; `annotations[].{id,
//! image_id, category_id, bbox, area, iscrowd}`; `categories[].id`. Results:
//! `[].{image_id, category_id, bbox, score}`. Ids are JSON integers; `iscrowd`
//! is 0/1 (any integer, non-zero = crowd) or a boolean; `bbox` is 4 numbers.

use std::path::Path;

use motdetr_geometry::BoxXywh;
use serde_json::{Map, Value};

use super::dataset::{CocoAnnotation, CocoCategory, CocoDetection, CocoDets, CocoGt, CocoImage};
use crate::error::MetricsError;

/// Reports errors for one file.
struct Ctx<'a> {
    source: &'a str,
}

impl Ctx<'_> {
    fn err(&self, field: impl Into<String>, message: impl Into<String>) -> MetricsError {
        MetricsError::CocoField {
            source_name: self.source.to_string(),
            field: field.into(),
            message: message.into(),
        }
    }

    fn parse(&self, text: &str) -> Result<Value, MetricsError> {
        serde_json::from_str(text).map_err(|error| MetricsError::CocoJson {
            source_name: self.source.to_string(),
            error,
        })
    }

    fn array<'v>(
        &self,
        obj: &'v Map<String, Value>,
        key: &str,
        path: &str,
    ) -> Result<&'v Vec<Value>, MetricsError> {
        match obj.get(key) {
            Some(Value::Array(a)) => Ok(a),
            Some(other) => Err(self.err(
                join(path, key),
                format!("expected an array, found {}", kind(other)),
            )),
            None => Err(self.err(join(path, key), "missing")),
        }
    }

    fn object<'v>(&self, v: &'v Value, path: &str) -> Result<&'v Map<String, Value>, MetricsError> {
        v.as_object()
            .ok_or_else(|| self.err(path, format!("expected an object, found {}", kind(v))))
    }

    fn field<'v>(
        &self,
        obj: &'v Map<String, Value>,
        key: &str,
        path: &str,
    ) -> Result<&'v Value, MetricsError> {
        obj.get(key)
            .ok_or_else(|| self.err(join(path, key), "missing"))
    }

    fn int(&self, obj: &Map<String, Value>, key: &str, path: &str) -> Result<i64, MetricsError> {
        let v = self.field(obj, key, path)?;
        v.as_i64().ok_or_else(|| {
            self.err(
                join(path, key),
                format!("expected an integer, found {}", show(v)),
            )
        })
    }

    fn number(&self, obj: &Map<String, Value>, key: &str, path: &str) -> Result<f64, MetricsError> {
        let v = self.field(obj, key, path)?;
        as_finite(v).ok_or_else(|| {
            self.err(
                join(path, key),
                format!("expected a finite number, found {}", show(v)),
            )
        })
    }

    fn bbox(&self, obj: &Map<String, Value>, path: &str) -> Result<BoxXywh, MetricsError> {
        let field = join(path, "bbox");
        let v = self.field(obj, "bbox", path)?;
        let a = v
            .as_array()
            .ok_or_else(|| self.err(&field, format!("expected [x, y, w, h], found {}", show(v))))?;
        if a.len() != 4 {
            return Err(self.err(
                &field,
                format!("expected 4 numbers [x, y, w, h], found {}", a.len()),
            ));
        }
        let mut xywh = [0.0; 4];
        for (i, x) in a.iter().enumerate() {
            xywh[i] = as_finite(x).ok_or_else(|| {
                self.err(
                    format!("{field}[{i}]"),
                    format!("expected a finite number, found {}", show(x)),
                )
            })?;
        }
        Ok(BoxXywh::new(xywh[0], xywh[1], xywh[2], xywh[3]))
    }

    fn iscrowd(&self, obj: &Map<String, Value>, path: &str) -> Result<bool, MetricsError> {
        match self.field(obj, "iscrowd", path)? {
            Value::Bool(b) => Ok(*b),
            v => v.as_i64().map(|i| i != 0).ok_or_else(|| {
                self.err(
                    join(path, "iscrowd"),
                    format!("expected 0, 1 or a boolean, found {}", show(v)),
                )
            }),
        }
    }
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

/// A JSON number as a finite f64 (serde_json refuses NaN and infinities in the
/// text, but a literal like `1e999` must not slip through as infinity).
fn as_finite(v: &Value) -> Option<f64> {
    v.as_f64().filter(|x| x.is_finite())
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// The value for an error message, shortened.
fn show(v: &Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 40 {
        format!("{}...", s.chars().take(40).collect::<String>())
    } else {
        s
    }
}

fn read_text(path: &Path) -> Result<String, MetricsError> {
    std::fs::read_to_string(path).map_err(|source| MetricsError::Io {
        path: path.to_path_buf(),
        cause: source,
    })
}

impl CocoGt {
    /// Reads a COCO ground-truth file.
    pub fn from_json_file(path: impl AsRef<Path>) -> Result<Self, MetricsError> {
        let path = path.as_ref();
        Self::from_json_str(&read_text(path)?, &path.display().to_string())
    }

    /// Parses COCO ground-truth JSON; `source` names it in errors.
    pub fn from_json_str(text: &str, source: &str) -> Result<Self, MetricsError> {
        let ctx = Ctx { source };
        let root = ctx.parse(text)?;
        let root = root.as_object().ok_or_else(|| {
            ctx.err(
                "(top level)",
                format!(
                    "expected an object with images, annotations, categories, found {}",
                    kind(&root)
                ),
            )
        })?;

        let images = ctx
            .array(root, "images", "")?
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let path = format!("images[{i}]");
                Ok(CocoImage {
                    id: ctx.int(ctx.object(v, &path)?, "id", &path)?,
                })
            })
            .collect::<Result<Vec<_>, MetricsError>>()?;

        let categories = ctx
            .array(root, "categories", "")?
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let path = format!("categories[{i}]");
                let obj = ctx.object(v, &path)?;
                let name = match obj.get("name") {
                    None => String::new(),
                    Some(Value::String(s)) => s.clone(),
                    Some(other) => {
                        return Err(ctx.err(
                            join(&path, "name"),
                            format!("expected a string, found {}", show(other)),
                        ));
                    }
                };
                Ok(CocoCategory {
                    id: ctx.int(obj, "id", &path)?,
                    name,
                })
            })
            .collect::<Result<Vec<_>, MetricsError>>()?;

        let annotations = ctx
            .array(root, "annotations", "")?
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let path = format!("annotations[{i}]");
                let obj = ctx.object(v, &path)?;
                Ok(CocoAnnotation {
                    id: ctx.int(obj, "id", &path)?,
                    image_id: ctx.int(obj, "image_id", &path)?,
                    category_id: ctx.int(obj, "category_id", &path)?,
                    bbox: ctx.bbox(obj, &path)?,
                    area: ctx.number(obj, "area", &path)?,
                    iscrowd: ctx.iscrowd(obj, &path)?,
                })
            })
            .collect::<Result<Vec<_>, MetricsError>>()?;

        Self::with_name(source, images, categories, annotations)
    }
}

impl CocoDets {
    /// Reads a COCO results list (`[{image_id, category_id, bbox, score}, ...]`).
    pub fn from_json_file(path: impl AsRef<Path>) -> Result<Self, MetricsError> {
        let path = path.as_ref();
        Self::from_json_str(&read_text(path)?, &path.display().to_string())
    }

    /// Parses a COCO results list; `source` names it in errors. An empty list
    /// is valid (every AP is then 0 where there is ground truth).
    pub fn from_json_str(text: &str, source: &str) -> Result<Self, MetricsError> {
        let ctx = Ctx { source };
        let root = ctx.parse(text)?;
        let list = root.as_array().ok_or_else(|| {
            ctx.err(
                "(top level)",
                format!("expected an array of detections, found {}", kind(&root)),
            )
        })?;
        let detections = list
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let path = format!("[{i}]");
                let obj = ctx.object(v, &path)?;
                Ok(CocoDetection {
                    image_id: ctx.int(obj, "image_id", &path)?,
                    category_id: ctx.int(obj, "category_id", &path)?,
                    bbox: ctx.bbox(obj, &path)?,
                    score: ctx.number(obj, "score", &path)?,
                })
            })
            .collect::<Result<Vec<_>, MetricsError>>()?;
        Self::with_name(source, detections)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GT: &str = r#"{"images": [{"id": 1, "file_name": "a.png"}, {"id": 2}],
        "annotations": [{"id": 1, "image_id": 1, "category_id": 3, "bbox": [1, 2, 3, 4],
                         "area": 12, "iscrowd": 0, "seq": 4, "track_id": 17}],
        "categories": [{"id": 3, "name": "tomato"}]}"#;

    fn gt_err(text: &str) -> String {
        CocoGt::from_json_str(text, "gt.json")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn reads_ground_truth_with_extra_fields() {
        let gt = CocoGt::from_json_str(GT, "gt.json").unwrap();
        assert_eq!(gt.image_ids(), &[1, 2]);
        assert_eq!(gt.categories()[0].name, "tomato");
        let a = gt.annotations()[0];
        assert_eq!(a.bbox, BoxXywh::new(1.0, 2.0, 3.0, 4.0));
        assert_eq!((a.area, a.iscrowd), (12.0, false));
    }

    #[test]
    fn ground_truth_errors_name_file_and_field() {
        let e = gt_err("{\"images\": [");
        assert!(e.starts_with("gt.json: malformed JSON"), "{e}");
        let e = gt_err(&GT.replace("\"area\": 12,", ""));
        assert_eq!(e, "gt.json: annotations[0].area: missing");
        let e = gt_err(&GT.replace("[1, 2, 3, 4]", "[1, 2, -3, 4]"));
        assert!(e.starts_with("gt.json: annotations[0].bbox: "), "{e}");
        let e = gt_err(&GT.replace("[1, 2, 3, 4]", "[1, 2, 3]"));
        assert!(
            e.contains("annotations[0].bbox") && e.contains("4 numbers"),
            "{e}"
        );
        let e = gt_err(&GT.replace("[1, 2, 3, 4]", "[1, 2, \"3\", 4]"));
        assert!(e.contains("annotations[0].bbox[2]"), "{e}");
        let e = gt_err(&GT.replace("[1, 2, 3, 4]", "[1, 2, 1e999, 4]"));
        assert!(
            e.contains("annotations[0].bbox[2]") || e.contains("malformed JSON"),
            "{e}"
        );
        let e = gt_err(&GT.replace("\"image_id\": 1", "\"image_id\": 9"));
        assert!(e.contains("annotations[0].image_id"), "{e}");
        let e = gt_err(&GT.replace("{\"id\": 2}", "{\"id\": 2.5}"));
        assert!(e.contains("images[1].id") && e.contains("integer"), "{e}");
        let e = gt_err("[]");
        assert!(e.contains("(top level)"), "{e}");
        let e = gt_err(&GT.replace("\"categories\"", "\"cats\""));
        assert_eq!(e, "gt.json: categories: missing");
        let e = gt_err(&GT.replace("\"iscrowd\": 0", "\"iscrowd\": \"no\""));
        assert!(e.contains("annotations[0].iscrowd"), "{e}");
    }

    #[test]
    fn iscrowd_accepts_integers_and_booleans() {
        let gt =
            CocoGt::from_json_str(&GT.replace("\"iscrowd\": 0", "\"iscrowd\": true"), "g").unwrap();
        assert!(gt.annotations()[0].iscrowd);
        let gt =
            CocoGt::from_json_str(&GT.replace("\"iscrowd\": 0", "\"iscrowd\": 1"), "g").unwrap();
        assert!(gt.annotations()[0].iscrowd);
    }

    #[test]
    fn results_list_errors_name_file_and_index() {
        let ok = r#"[{"image_id": 1, "category_id": 3, "bbox": [0, 0, 5, 5], "score": 0.5, "segmentation": []}]"#;
        assert_eq!(CocoDets::from_json_str(ok, "d.json").unwrap().len(), 1);
        assert!(CocoDets::from_json_str("[]", "d.json").unwrap().is_empty());
        let e = CocoDets::from_json_str(&ok.replace("\"score\": 0.5", "\"score\": null"), "d.json")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("d.json: [0].score: "), "{e}");
        let e = CocoDets::from_json_str(&ok.replace(", \"score\": 0.5", ""), "d.json")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "d.json: [0].score: missing");
        let e = CocoDets::from_json_str("{}", "d.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("(top level)"), "{e}");
    }

    #[test]
    fn missing_file_is_an_io_error_naming_it() {
        let e = CocoGt::from_json_file("/nonexistent/gt.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/gt.json"), "{e}");
    }
}
