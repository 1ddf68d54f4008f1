//! Sets `cfg(headway_dsp)` when compiling for a Cortex-M core with the DSP
//! extension (thumbv7em: Cortex-M4/M7), which selects the SMLAL kernel of
//! `policy::kernel::dsp`. Needed because ARM target features such as `dsp`
//! are not exposed as `cfg(target_feature)` on the stable toolchain.

fn main() {
    println!("cargo::rustc-check-cfg=cfg(headway_dsp)");
    println!("cargo::rerun-if-env-changed=TARGET");
    let target = std::env::var("TARGET").unwrap_or_default();
    let arch = std::env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    let features = std::env::var("CARGO_CFG_TARGET_FEATURE").unwrap_or_default();
    let dsp_feature = features.split(',').any(|f| f == "dsp");
    if arch == "arm" && (target.starts_with("thumbv7em-") || dsp_feature) {
        println!("cargo::rustc-cfg=headway_dsp");
    }
}
