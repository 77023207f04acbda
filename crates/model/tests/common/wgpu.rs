//! What the wgpu test binaries share: finding an adapter (or saying why there is none)
//! and reporting on stderr.
#![allow(dead_code)] // each binary uses its own part

use std::io::Write;

use burn::prelude::Device;

pub const REQUIRE_ENV: &str = "MOTDETR_REQUIRE_WGPU";

/// Written straight to stderr: libtest captures `println!` / `eprintln!` of passing tests,
/// and a skip must be visible in a plain `cargo test` log.
pub fn say(msg: &str) {
    let _ = writeln!(std::io::stderr(), "wgpu: {msg}");
}

pub fn required() -> bool {
    std::env::var(REQUIRE_ENV).is_ok_and(|v| !v.is_empty() && v != "0")
}

/// A wgpu device and a description of its adapter, or why there is none. Burn's lazy
/// `Device::wgpu(..)` panics on first use without an adapter; `wgpu_options().init*()`
/// returns an error instead, and `catch_unwind` covers a panicking driver as well.
pub fn wgpu_device() -> Result<(Device, String), String> {
    let probe = std::panic::catch_unwind(|| Device::wgpu_options().init_with_setup());
    match probe {
        Ok(Ok((device, setup))) => {
            let info = setup.adapter.get_info();
            Ok((
                device,
                format!(
                    "{} ({:?}, {:?}, driver {} {})",
                    info.name, info.backend, info.device_type, info.driver, info.driver_info
                ),
            ))
        }
        Ok(Err(e)) => Err(e.to_string()),
        Err(panic) => Err(panic
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "wgpu initialisation panicked".into())),
    }
}
