#!/usr/bin/env python3
"""Golden vector for signed weight files, from an independent Ed25519
implementation (pyca/cryptography, OpenSSL's): the IPIN fixture signed for
release 7 with RFC 8032's first test seed, as docs/weight-format.md lays the
trailer out. tests/tests/signing.rs checks that magloc signs to exactly
these bytes and that its verifier accepts them.

    pip install -r tools/requirements-golden.txt
    python3 tools/golden_signature.py [--output PATH]
"""
import argparse
import json
import pathlib
import struct

from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

ROOT = pathlib.Path(__file__).resolve().parent.parent
ap = argparse.ArgumentParser()
ap.add_argument("--output", default=str(ROOT / "tests/fixtures/signature-golden.json"))
args = ap.parse_args()
SEED = bytes.fromhex("9d61b19deffd5a60ba844af492ec2cc44449c5697b326919703bac031cae7f60")
RELEASE = 7

body = (ROOT / "tests/fixtures/ipin-floor0.mlw").read_bytes()
key = Ed25519PrivateKey.from_private_bytes(SEED)
pk = key.public_key().public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
message = body + b"MLWSIG01" + struct.pack("<II", len(body), RELEASE) + pk[:8]
sig = key.sign(message)
key.public_key().verify(sig, message)
out = {
    "source": "pyca/cryptography " + __import__("cryptography").__version__,
    "file": "tests/fixtures/ipin-floor0.mlw",
    "seed": SEED.hex(),
    "public_key": pk.hex(),
    "release": RELEASE,
    "trailer": (message[len(body):] + sig).hex(),
}
pathlib.Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
print(out["trailer"][:32], "...")
