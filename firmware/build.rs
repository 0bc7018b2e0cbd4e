//! Puts `memory.x` on the linker's path and checks that the data `include_bytes!` embeds
//! exists (it is generated, not committed).
use std::path::Path;

fn main() {
    let out = std::env::var("OUT_DIR").expect("OUT_DIR");
    std::fs::copy("memory.x", Path::new(&out).join("memory.x")).expect("copy memory.x");
    println!("cargo:rustc-link-search={out}");
    println!("cargo:rerun-if-changed=memory.x");
    for f in ["data/small.lut", "data/backgrounds.bin"] {
        println!("cargo:rerun-if-changed={f}");
        if !Path::new(f).exists() {
            panic!(
                "{f} is missing: generate the firmware data first with\n  \
                 cargo run -p freespace-host -- export-firmware firmware/data\n(from the workspace root)"
            );
        }
    }
}
