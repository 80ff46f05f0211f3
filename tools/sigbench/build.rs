//! memory.x (the firmware's), and the golden vector as files for
//! include_bytes!: the message (the IPIN fixture and its trailer up to the
//! signature), the public key and the signature, all from
//! tests/fixtures/signature-golden.json (pyca/cryptography).
use std::path::PathBuf;

fn hex(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap());
    std::fs::copy("../../firmware/memory-qemu.x", out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());
    let g = "../../tests/fixtures/signature-golden.json";
    println!("cargo:rerun-if-changed={g}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(g).unwrap()).unwrap();
    let mut msg = std::fs::read(format!("../../{}", v["file"].as_str().unwrap())).unwrap();
    let trailer = hex(v["trailer"].as_str().unwrap());
    msg.extend_from_slice(&trailer[..24]);
    std::fs::write(out.join("msg.bin"), &msg).unwrap();
    std::fs::write(out.join("sig.bin"), &trailer[24..]).unwrap();
    std::fs::write(out.join("pk.bin"), hex(v["public_key"].as_str().unwrap())).unwrap();
}
