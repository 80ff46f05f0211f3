//! Signed weight files through the `magloc` binary: keygen, sign, verify,
//! export --sign, flash's refusals; and the signature bytes against an
//! independent Ed25519 (pyca/cryptography, `tools/golden_signature.py`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn magloc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_magloc"))
        .args(args)
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

/// magloc signs the IPIN fixture to exactly the trailer pyca/cryptography
/// computed, and verifies it.
#[test]
fn signatures_are_the_independent_implementations_bytes() {
    let g: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("tests/fixtures/signature-golden.json")).unwrap(),
    )
    .unwrap();
    let body = std::fs::read(root().join(g["file"].as_str().unwrap())).unwrap();
    let seed: [u8; 32] = hex(g["seed"].as_str().unwrap()).try_into().unwrap();
    let pk: [u8; 32] = hex(g["public_key"].as_str().unwrap()).try_into().unwrap();
    let release = g["release"].as_u64().unwrap() as u32;
    assert_eq!(magloc_shared::format::signature::public_key(&seed), pk);
    let ours = magloc_shared::format::signature::sign(&body, release, &seed).unwrap();
    assert_eq!(&ours[..body.len()], &body[..]);
    assert_eq!(ours[body.len()..], hex(g["trailer"].as_str().unwrap())[..]);
    let mut theirs = body.clone();
    theirs.extend(hex(g["trailer"].as_str().unwrap()));
    let s = magloc_shared::format::signature::verify(&theirs, &[pk]).unwrap();
    assert_eq!(s.release, release);
}

/// keygen, export --sign, verify; verify refuses every single-byte change
/// (sampled over the whole file and every trailer byte), a wrong key and
/// an unsigned file; sign re-signs; flash refuses before writing.
#[test]
fn keygen_sign_verify_and_flash_refusals_through_the_binary() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ds = d.to_str().unwrap();
    let o = magloc(&["keygen", "--output", ds, "--name", "owner"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        !text(&o).contains(&std::fs::read_to_string(d.join("owner.secret")).unwrap()[26..90]),
        "keygen printed the secret"
    );
    let o = magloc(&["keygen", "--output", ds, "--name", "owner"]);
    assert!(
        !o.status.success() && text(&o).contains("never overwritten"),
        "{}",
        text(&o)
    );
    assert!(magloc(&["keygen", "--output", ds, "--name", "other"])
        .status
        .success());
    let (secret, public, other) = (
        d.join("owner.secret"),
        d.join("owner.pub"),
        d.join("other.pub"),
    );
    let s = |p: &Path| p.to_str().unwrap().to_string();

    // export --sign: the floor localiser of the simulator's default config.
    let signed = d.join("signed.mlw");
    let cfg = root().join("configs/sim-new-routes-tune.toml");
    let o = magloc(&[
        "export",
        "--config",
        &s(&cfg),
        "--localiser",
        "floor",
        "--output",
        &s(&signed),
        "--sign",
        &s(&secret),
        "--release",
        "4",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("for release 4"), "{}", text(&o));
    let o = magloc(&["verify", "--weights", &s(&signed), "--key", &s(&public)]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("good signature") && text(&o).contains("release 4"));

    let bytes = std::fs::read(&signed).unwrap();
    let n = bytes.len();
    let bad = d.join("bad.mlw");
    let mut positions: Vec<usize> = (0..n).step_by(n / 97).collect();
    positions.extend(n - 88..n);
    for &i in &positions {
        let mut b = bytes.clone();
        b[i] = b[i].wrapping_add(0x41);
        std::fs::write(&bad, &b).unwrap();
        let o = magloc(&["verify", "--weights", &s(&bad), "--key", &s(&public)]);
        assert!(!o.status.success(), "byte {i} of {n} changed: {}", text(&o));
        assert!(text(&o).contains("bad.mlw: "), "byte {i}: {}", text(&o));
    }
    let o = magloc(&["verify", "--weights", &s(&signed), "--key", &s(&other)]);
    assert!(
        !o.status.success() && text(&o).contains("not a trusted key"),
        "{}",
        text(&o)
    );
    let unsigned = root().join("tests/fixtures/ipin-floor0.mlw");
    let o = magloc(&["verify", "--weights", &s(&unsigned), "--key", &s(&public)]);
    assert!(
        !o.status.success() && text(&o).contains("unsigned"),
        "{}",
        text(&o)
    );
    let o = magloc(&["verify", "--weights", &s(&signed), "--key", &s(&secret)]);
    assert!(
        !o.status.success() && text(&o).contains("a secret key"),
        "{}",
        text(&o)
    );

    // sign: an unsigned file, then re-signed for another release.
    let resigned = d.join("resigned.mlw");
    let o = magloc(&[
        "sign",
        "--weights",
        &s(&unsigned),
        "--key",
        &s(&secret),
        "--release",
        "9",
        "--output",
        &s(&resigned),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = magloc(&[
        "sign",
        "--weights",
        &s(&resigned),
        "--key",
        &s(&secret),
        "--release",
        "10",
        "--output",
        &s(&resigned),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = magloc(&["verify", "--weights", &s(&resigned), "--key", &s(&public)]);
    assert!(
        o.status.success() && text(&o).contains("release 10"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::metadata(&resigned).unwrap().len(),
        std::fs::metadata(&unsigned).unwrap().len() + 88
    );
    let o = magloc(&[
        "sign",
        "--weights",
        &s(&unsigned),
        "--key",
        &s(&secret),
        "--release",
        "0",
        "--output",
        &s(&d.join("zero.mlw")),
    ]);
    assert!(
        !o.status.success() && !d.join("zero.mlw").exists(),
        "{}",
        text(&o)
    );

    // flash: unsigned, another key, a changed byte: refused, nothing written.
    let image = d.join("slots.bin");
    for (file, key, why) in [
        (&unsigned, &public, "unsigned"),
        (&signed, &other, "not a trusted key"),
        (&bad, &public, "does not match"),
    ] {
        let o = magloc(&[
            "flash",
            "--weights",
            &s(file),
            "--key",
            &s(key),
            "--qemu-image",
            &s(&image),
        ]);
        assert!(!o.status.success(), "{}", text(&o));
        assert!(
            text(&o).contains(why) && text(&o).contains("nothing written"),
            "{}",
            text(&o)
        );
        assert!(!image.exists());
    }
    let o = magloc(&[
        "flash",
        "--weights",
        &s(&resigned),
        "--key",
        &s(&public),
        "--qemu-image",
        &s(&image),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    // A lower release than the one in service: the board would refuse it.
    let o = magloc(&[
        "flash",
        "--weights",
        &s(&signed),
        "--key",
        &s(&public),
        "--qemu-image",
        &s(&d.join("next.bin")),
        "--from",
        &s(&image),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("rollback"),
        "{}",
        text(&o)
    );
}
