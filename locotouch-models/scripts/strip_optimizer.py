#!/usr/bin/env python3
"""Writes a policy-only copy of a locotouch safetensors checkpoint: every tensor but the
optimizer's (`optimizer.*`), the same metadata, keys sorted, offsets recomputed, the header
padded to 8 bytes (as locotouch_policy::checkpoint::save writes it). The values are copied
byte for byte, so the policy is the same to the bit; `tests/tests/shipped_models.rs` checks it.

    python3 locotouch-models/scripts/strip_optimizer.py \
        models/teacher_warm/ppo_last.safetensors models/teacher_warm/policy.safetensors
"""
import json
import struct
import sys


def main(src: str, dst: str) -> None:
    raw = open(src, "rb").read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    data = raw[8 + n :]
    meta = header.pop("__metadata__", None)
    kept = sorted(k for k in header if not k.startswith("optimizer."))
    out_header = {}
    if meta is not None:
        out_header["__metadata__"] = dict(sorted(meta.items()))
    chunks = []
    offset = 0
    for name in kept:
        entry = header[name]
        begin, end = entry["data_offsets"]
        chunk = data[begin:end]
        out_header[name] = {
            "dtype": entry["dtype"],
            "shape": entry["shape"],
            "data_offsets": [offset, offset + len(chunk)],
        }
        chunks.append(chunk)
        offset += len(chunk)
    text = json.dumps(out_header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    with open(dst, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for chunk in chunks:
            f.write(chunk)
    print(f"{dst}: {len(kept)} tensors, {8 + len(text) + offset} bytes (from {len(raw)})")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: strip_optimizer.py <checkpoint> <policy-only copy>")
    main(sys.argv[1], sys.argv[2])
