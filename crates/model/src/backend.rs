//! Run-time backend choice. Burn 0.22 picks the backend through the `Device`; the model code
//! is the same for all.
//!
//! * `flex`: Burn's pure-Rust CPU backend, the default (training and tests);
//! * `ndarray`: the older CPU backend (deprecated upstream), kept as an independent
//!   cross-check in tests;
//! * `wgpu`: GPU through wgpu, only with the crate's `gpu` feature (slow to build).
//!   `tests/wgpu_smoke.rs` checks it against flex (on Mesa's lavapipe in CI).

use burn::prelude::*;

use crate::error::ModelError;

#[cfg(test)]
pub(crate) mod testing;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Backend {
    Flex,
    NdArray,
    Wgpu,
}

impl Backend {
    /// Parses `flex`, `ndarray` or `wgpu`.
    pub fn parse(name: &str) -> Result<Self, ModelError> {
        match name {
            "flex" => Ok(Self::Flex),
            "ndarray" => Ok(Self::NdArray),
            "wgpu" => Ok(Self::Wgpu),
            _ => Err(ModelError::Backend {
                name: name.to_string(),
                reason: "known backends: flex, ndarray, wgpu".into(),
            }),
        }
    }

    /// Inference device (no gradients).
    pub fn device(self) -> Result<Device, ModelError> {
        match self {
            Self::Flex => Ok(Device::flex()),
            #[allow(deprecated)] // burn-ndarray is deprecated upstream; kept as a cross-check
            Self::NdArray => Ok(Device::ndarray()),
            #[cfg(feature = "gpu")]
            Self::Wgpu => Ok(Device::wgpu(Default::default())),
            #[cfg(not(feature = "gpu"))]
            Self::Wgpu => Err(ModelError::Backend {
                name: "wgpu".into(),
                reason: "built without the `gpu` feature".into(),
            }),
        }
    }

    /// Training device: the same with autodiff.
    pub fn training_device(self) -> Result<Device, ModelError> {
        Ok(self.device()?.autodiff())
    }
}

/// The most devices one list may name (`flex:N` with a large N is gradient accumulation
/// over N shards; more shards than that is a typo, not a plan).
pub const MAX_DEVICES: usize = 64;

/// The training devices of a device list (for [`crate::data_parallel::DataParallelTrainer`]),
/// autodiff, the main device first:
///
/// * `flex` / `flex:N`: flex, N times (flex is one device: its shards run one after the
///   other, i.e. gradient accumulation over N shards);
/// * `ndarray` / `ndarray:N`: the same on ndarray;
/// * `wgpu` / `wgpu:I,J,...`: the discrete GPUs I, J, ... (feature `gpu`; `wgpu` alone is the
///   default adapter).
pub fn parse_devices(list: &str) -> Result<Vec<Device>, ModelError> {
    let bad = |reason: String| ModelError::Backend {
        name: list.to_string(),
        reason,
    };
    let (name, spec) = list.split_once(':').unwrap_or((list, ""));
    let backend = Backend::parse(name)
        .map_err(|_| bad("a device list is flex[:N], ndarray[:N] or wgpu[:I,J,...]".into()))?;
    let count = |spec: &str| -> Result<usize, ModelError> {
        match spec {
            "" => Ok(1),
            n => n
                .parse::<usize>()
                .ok()
                .filter(|n| (1..=MAX_DEVICES).contains(n))
                .ok_or_else(|| bad(format!("`{n}` is not a device count in [1, {MAX_DEVICES}]"))),
        }
    };
    match backend {
        Backend::Flex | Backend::NdArray => {
            let device = backend.training_device()?;
            Ok(vec![device; count(spec)?])
        }
        Backend::Wgpu if spec.is_empty() => Ok(vec![backend.training_device()?]),
        Backend::Wgpu => {
            let indices: Vec<usize> = spec
                .split(',')
                .map(|i| {
                    i.trim()
                        .parse()
                        .map_err(|_| bad(format!("`{i}` is not a GPU index")))
                })
                .collect::<Result<_, _>>()?;
            if indices.len() > MAX_DEVICES {
                return Err(bad(format!("more than {MAX_DEVICES} GPUs")));
            }
            wgpu_devices(&indices).map_err(bad)
        }
    }
}

#[cfg(feature = "gpu")]
fn wgpu_devices(indices: &[usize]) -> Result<Vec<Device>, String> {
    use burn::tensor::DeviceKind;
    Ok(indices
        .iter()
        .map(|&i| Device::wgpu(DeviceKind::DiscreteGpu(i)).autodiff())
        .collect())
}

#[cfg(not(feature = "gpu"))]
fn wgpu_devices(_: &[usize]) -> Result<Vec<Device>, String> {
    Err("built without the `gpu` feature".into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MotDetrConfig;

    #[test]
    fn device_lists_parse_or_name_what_is_wrong() {
        let flex = Backend::Flex.training_device().unwrap();
        assert_eq!(parse_devices("flex").unwrap(), [flex.clone()]);
        assert_eq!(parse_devices("flex:3").unwrap(), vec![flex; 3]);
        assert_eq!(parse_devices("ndarray:2").unwrap().len(), 2);
        assert!(
            parse_devices("flex:2")
                .unwrap()
                .iter()
                .all(|d| d.is_autodiff())
        );
        for (list, says) in [
            ("flex:0", "`0` is not a device count"),
            ("flex:x", "`x` is not a device count"),
            ("flex:1000", "in [1, 64]"),
            ("tpu:1", "flex[:N], ndarray[:N] or wgpu[:I,J,...]"),
            ("wgpu:a", "`a` is not a GPU index"),
        ] {
            let e = parse_devices(list).unwrap_err().to_string();
            assert!(e.contains(says) && e.contains(list), "{list}: {e}");
        }
        #[cfg(not(feature = "gpu"))]
        assert!(
            parse_devices("wgpu:0,1")
                .unwrap_err()
                .to_string()
                .contains("gpu")
        );
    }
    use crate::loss::matcher::to_f32;
    use crate::motdetr::MotDetr;
    use burn::store::{ModuleSnapshot, SafetensorsStore};

    /// The same tiny network (weights copied through a safetensors round trip in memory)
    /// gives the same outputs on flex and ndarray.
    #[test]
    fn flex_and_ndarray_agree_on_a_tiny_model() {
        let cfg = MotDetrConfig::preset("tiny-3d").unwrap().with_num_ids(3);
        let flex = Backend::Flex.device().unwrap();
        let nd = Backend::NdArray.device().unwrap();
        let model_flex = cfg.init_seeded(&flex, 1);
        let mut save = SafetensorsStore::from_bytes(None);
        model_flex.save_into(&mut save).unwrap();
        let bytes = save.get_bytes().unwrap();
        let mut model_nd: MotDetr = cfg.init(&nd);
        let result = model_nd
            .load_from(&mut SafetensorsStore::from_bytes(Some(bytes)))
            .unwrap();
        assert!(
            result.missing.is_empty() && result.errors.is_empty(),
            "{result}"
        );

        let input: Vec<f32> = (0..3 * 64 * 64)
            .map(|i| ((i * 31) % 97) as f32 / 97.0)
            .collect();
        let run = |m: &MotDetr, d: &Device| {
            let x = Tensor::<4>::from_data(TensorData::new(input.clone(), [1, 3, 64, 64]), d);
            let o = m.forward(x.clone(), Some(x.flip([3])));
            [to_f32(o.logits), to_f32(o.boxes), to_f32(o.embeddings)]
        };
        let a = run(&model_flex, &flex);
        let b = run(&model_nd, &nd);
        for (x, y) in a.iter().zip(&b) {
            let worst = x
                .iter()
                .zip(y)
                .map(|(p, q)| (p - q).abs())
                .fold(0f32, f32::max);
            assert!(worst < 1e-4, "max difference {worst}");
        }
    }

    #[test]
    fn names_parse() {
        assert_eq!(Backend::parse("flex").unwrap(), Backend::Flex);
        assert!(Backend::parse("cuda").is_err());
        #[cfg(not(feature = "gpu"))]
        assert!(Backend::Wgpu.device().is_err());
    }
}
